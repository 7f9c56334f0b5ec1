"""The setpoint rules every device on the bus follows, real driver or twin backend alike.

A device stops when its newest setpoint is older than ``timeout`` (100 ms by default) or the runtime's liveliness
token disappears, whichever comes first, and stays stopped until a fresh setpoint arrives from a live runtime.
Setpoints are refused while the runtime's token is absent, while an e-stop is latched, and when their sequence
number does not increase (a restarted runtime counts from 1 again, which is allowed).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import zenoh

from runtime.bus import messages as m
from runtime.bus.keys import Keys
from runtime.bus.liveliness import AliveWatch
from runtime.bus.stamps import SeqTracker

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
    """

    def __init__(self, session: zenoh.Session, keys: Keys, name: str, timeout: float, period: float,
                 stop: Callable[[], None], lock: threading.RLock | None = None):
        self.name = name
        self.timeout = timeout
        self.period = period
        self.lock = lock or threading.RLock()
        self.state = m.STATE_IDLE
        self.detail = ""
        self.seq = SeqTracker()
        self.last_rx = math.nan  # monotonic [s]
        self.stops = 0
        self.last_stop: tuple[float, str] | None = None  # (monotonic time [s], reason)
        self._stop_device = stop
        self._runtime_seen = 0
        self._closing = threading.Event()
        self.runtime = AliveWatch(session, keys.alive_runtime, self._on_runtime)
        self._thread = threading.Thread(target=self._loop, name=f"{name}-watchdog", daemon=True)
        self._thread.start()

    def accept(self, seq: int, t_rx: float) -> bool:
        """Book one decoded setpoint; False if it must not reach the hardware."""
        with self.lock:
            if not self.runtime.alive:
                self.detail = "setpoint refused: runtime not alive"
                return False
            if self.runtime.appeared != self._runtime_seen:
                self._runtime_seen = self.runtime.appeared
                self.seq = SeqTracker()
            if not self.seq.accept(seq) or self.state == m.STATE_ESTOP:
                return False
            self.last_rx = t_rx
            if self.state != m.STATE_ACTIVE:
                log.info("%s active (setpoint %d)", self.name, seq)
                self.state, self.detail = m.STATE_ACTIVE, ""  # the stop reason is history now
            return True

    def age(self, now: float | None = None) -> float:
        """Age of the newest accepted setpoint [s]; NaN before the first."""
        now = time.monotonic() if now is None else now
        return now - self.last_rx if self.last_rx == self.last_rx else math.nan

    def check(self, now: float | None = None) -> None:
        """Stop the device if its setpoints went stale or the runtime is gone."""
        with self.lock:
            if self.state != m.STATE_ACTIVE:
                return
            if not self.runtime.alive:
                self.stop("runtime liveliness lost")
            elif self.age(now) > self.timeout:
                self.stop(f"setpoints older than {self.timeout * 1000:.0f} ms")

    def stop(self, reason: str, state: int = m.STATE_STOPPED) -> None:
        """Stop the device now and record why (an e-stop keeps its state)."""
        with self.lock:
            was = self.state
            if was != m.STATE_ESTOP:
                self.state = state
            self.detail = reason
            self.stops += 1
            self.last_stop = (time.monotonic(), reason)
            try:
                self._stop_device()
            except Exception as exc:  # keep running; the status says what failed
                self.state, self.detail = m.STATE_FAULT, f"stop failed: {exc!r}"
                log.exception("%s: stop failed", self.name)
        if was == m.STATE_ACTIVE:
            log.warning("%s stopped: %s", self.name, reason)

    def estop(self, engaged: bool) -> bool:
        """Latch (True) or release (False) an e-stop; returns whether the state changed."""
        with self.lock:
            if engaged and self.state != m.STATE_ESTOP:
                self.stop("e-stop", m.STATE_ESTOP)
                self.state = m.STATE_ESTOP
                return True
            if not engaged and self.state == m.STATE_ESTOP:
                self.state, self.detail = m.STATE_STOPPED, "e-stop released"
                log.warning("%s: e-stop released", self.name)
                return True
            return False

    def status_fields(self) -> dict:
        """The watchdog's part of a ``DriverStatus`` (keyword arguments of :func:`messages.driver_status`)."""
        with self.lock:
            return {"setpoint_seq": self.seq.last, "setpoint_age": self.age(), "lost": self.seq.lost,
                    "runtime_alive": self.runtime.alive}

    def _on_runtime(self, alive: bool) -> None:
        if not alive:
            self.check()

    def _loop(self) -> None:
        while not self._closing.wait(self.period):
            self.check()

    def close(self) -> None:
        self._closing.set()
        self._thread.join(timeout=2.0)
        self.runtime.close()
