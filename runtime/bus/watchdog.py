"""The setpoint rules every device on the bus follows, real driver or twin backend alike.

A device stops when its newest setpoint is older than ``timeout`` (100 ms by default) or the runtime's liveliness
token disappears, whichever comes first, and stays stopped until a fresh setpoint arrives from a live runtime.
A setpoint is refused, and counted by kind (:class:`~cograsp.runtime.bus.messages.Reject`), while the runtime's token is
absent (``NO_RUNTIME``), when its stamp is outside the receiver's clock's window (``STAMP_OLD``, ``STAMP_FUTURE``:
:data:`~cograsp.runtime.bus.stamps.STAMP_MAX_AGE`, :data:`~cograsp.runtime.bus.stamps.STAMP_MAX_LEAD`), when it is not
newer than the last one accepted (``REPLAY``: :class:`~cograsp.runtime.bus.stamps.StreamOrder`; a restarted runtime
starts a new stream), and while an e-stop is latched (``ESTOP``). Who sent it (the owner token) and what it holds are
checked before, by the device's subscriber.

Ages and stamps are read on the ``clock`` the watchdog is given (``cograsp.runtime.clock``: the wall clock on the
robots). On the twin's simulated clock the watchdog has no thread of its own: the twin's loop calls :meth:`check` at
every ``period`` of simulated time.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

import zenoh

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch
from cograsp.runtime.bus.messages import Reject, StopReason
from cograsp.runtime.bus.stamps import StreamOrder, stamp_age_fault
from cograsp.runtime.clock import WALL, Clock

log = logging.getLogger(__name__)


class SetpointWatchdog:
    """Setpoint gate and watchdog of one device.

    Args:
        session: the device's Zenoh session (for the runtime's liveliness token).
        keys: the fleet's keys.
        name: the device (``robot1/base``), for messages.
        timeout: setpoint age [s] beyond which the device is stopped.
        period: how often the watchdog thread looks [s].
        stop: stops the hardware now; called with ``lock`` held.
        lock: the device's lock (shared, so that setpoint handling and stops never interleave).
        clock: what ages and stamps are read on; a simulated one starts no thread (its owner calls ``check``).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, name: str, timeout: float, period: float,
                 stop: Callable[[], None], lock: threading.RLock | None = None, clock: Clock = WALL):
        self.name = name
        self.clock = clock
        self.timeout = timeout
        self.period = period
        self.lock = lock or threading.RLock()
        self.state = m.STATE_IDLE
        self.detail = ""
        self.stop_reason = StopReason.NONE
        self.seq = StreamOrder()
        self.last_rx = math.nan  # [s] on the clock
        self.stops = 0
        self.last_stop: tuple[float, str] | None = None  # (time [s] on the clock, reason)
        self.rejects: Counter[Reject] = Counter()  # setpoints refused here, by kind
        self._stop_device = stop
        self._runtime_seen = 0
        self._closing = threading.Event()
        self.runtime = AliveWatch(session, keys.alive_runtime, self._on_runtime, clock)
        self._thread: threading.Thread | None = None
        if not clock.simulated:
            self._thread = threading.Thread(target=self._loop, name=f"{name}-watchdog", daemon=True)
            self._thread.start()

    @property
    def rejected(self) -> int:
        return sum(self.rejects.values())

    def accept(self, msg: Any, t_rx: float, now_ns: int | None = None) -> bool:
        """Book one decoded, validated setpoint (``seq`` and ``header.stamp``) that arrived at ``t_rx`` ([s] on the
        clock); False (and counted in ``rejects``) if it must not reach the hardware. ``now_ns``: the receiver's
        stamp clock [ns] (default: the clock's now)."""
        now_ns = self.clock.time_ns() if now_ns is None else now_ns
        ns = m.stamp_ns(msg.header)
        with self.lock:
            if not self.runtime.alive:
                self.detail = "setpoint refused: runtime not alive"
                return self._refuse(Reject.NO_RUNTIME)
            fault = stamp_age_fault(ns, now_ns)
            if fault is not None:
                return self._refuse(Reject.STAMP_OLD if fault == "old" else Reject.STAMP_FUTURE)
            if self.runtime.appeared != self._runtime_seen:
                self._runtime_seen = self.runtime.appeared
                self.seq = StreamOrder()
            if not self.seq.accept(msg.seq, ns, now_ns):
                return self._refuse(Reject.REPLAY)
            if self.state == m.STATE_ESTOP:
                return self._refuse(Reject.ESTOP)
            self.last_rx = t_rx
            if self.state != m.STATE_ACTIVE:
                log.info("%s active (setpoint %d)", self.name, msg.seq)
                # the stop reason is history now
                self.state, self.detail, self.stop_reason = m.STATE_ACTIVE, "", StopReason.NONE
            return True

    def _refuse(self, kind: Reject) -> bool:
        self.rejects[kind] += 1
        n = self.rejects[kind]
        if n <= 3 or n % 1000 == 0:
            log.warning("%s: setpoint refused (%s, %d so far)", self.name, kind.name.lower(), n)
        return False

    def age(self, now: float | None = None) -> float:
        """Age of the newest accepted setpoint [s]; NaN before the first."""
        now = self.clock.now() if now is None else now
        return now - self.last_rx if self.last_rx == self.last_rx else math.nan

    def check(self, now: float | None = None) -> None:
        """Stop the device if its setpoints went stale or the runtime is gone."""
        with self.lock:
            if self.state != m.STATE_ACTIVE:
                return
            if not self.runtime.alive:
                self.stop("runtime liveliness lost", cause=StopReason.RUNTIME_LOST)
            elif self.age(now) > self.timeout:
                self.stop(f"setpoints older than {self.timeout * 1000:.0f} ms", cause=StopReason.SETPOINT_TIMEOUT)

    def stop(self, reason: str, state: int = m.STATE_STOPPED, cause: StopReason = StopReason.SHUTDOWN) -> None:
        """Stop the device now and record why: ``reason`` for a person, ``cause`` for a program (an e-stop keeps
        its state and its cause)."""
        with self.lock:
            was = self.state
            if was != m.STATE_ESTOP:
                self.state = state
                self.stop_reason = cause
            self.detail = reason
            self.stops += 1
            self.last_stop = (self.clock.now(), reason)
            try:
                self._stop_device()
            except Exception as exc:  # keep running; the status says what failed
                self.state, self.detail = m.STATE_FAULT, f"stop failed: {exc!r}"
                self.stop_reason = StopReason.FAILED
                log.exception("%s: stop failed", self.name)
        if was == m.STATE_ACTIVE:
            log.warning("%s stopped: %s", self.name, reason)

    def estop(self, engaged: bool) -> bool:
        """Latch (True) or release (False) an e-stop; returns whether the state changed."""
        with self.lock:
            if engaged and self.state != m.STATE_ESTOP:
                self.stop("e-stop", m.STATE_ESTOP, StopReason.ESTOP)
                self.state = m.STATE_ESTOP
                return True
            if not engaged and self.state == m.STATE_ESTOP:
                self.state, self.detail = m.STATE_STOPPED, "e-stop released"
                self.stop_reason = StopReason.ESTOP_RELEASED
                log.warning("%s: e-stop released", self.name)
                return True
            return False

    def status_fields(self) -> dict:
        """The watchdog's part of a ``DriverStatus`` (keyword arguments of :func:`messages.driver_status`)."""
        with self.lock:
            return {"setpoint_seq": self.seq.last, "setpoint_age": self.age(), "lost": min(self.seq.lost, 2**63),
                    "runtime_alive": self.runtime.alive, "stop_reason": self.stop_reason}

    def _on_runtime(self, alive: bool) -> None:
        if not alive:
            self.check()

    def _loop(self) -> None:
        while not self._closing.wait(self.period):
            self.check()

    def close(self) -> None:
        self._closing.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.runtime.close()
