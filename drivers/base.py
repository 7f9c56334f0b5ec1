"""The base class of every driver: bus connection, liveliness, status, and the setpoint watchdog.

A driver stops its hardware when its newest setpoint is older than ``safety.setpoint_timeout`` (100 ms) or the
runtime's liveliness token disappears, whichever comes first, and stays stopped until a fresh setpoint arrives
from a live runtime. Setpoints are refused while the runtime's token is absent, and after an e-stop until it is
released.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

from runtime.bus import messages as m
from runtime.bus.deploy import DeployConfig
from runtime.bus.keys import Keys
from runtime.bus.liveliness import AliveWatch, declare_token
from runtime.bus.pubsub import STATUS, Publisher, Subscriber
from runtime.bus.session import open_session
from runtime.bus.stamps import SeqTracker, Stamper
from runtime.errors import CograspError

log = logging.getLogger(__name__)


class DriverError(CograspError, RuntimeError):
    """A driver cannot run (SDK missing, hardware unreachable)."""


class Driver:
    """One driver process.

    Subclasses implement ``_connect_hardware``, ``_disconnect_hardware``, ``stop_hardware`` and, when they take
    setpoints, ``_declare`` (their subscribers, which call :meth:`_accept_setpoint`).

    Args:
        deploy: the deployment config.
        name: the driver's name and Zenoh role: ``<robot>/base``, ``<robot>/arm`` or ``mocap``.
        takes_setpoints: whether the watchdog applies (not for motion capture).
    """

    def __init__(self, deploy: DeployConfig, name: str, takes_setpoints: bool = True):
        self.deploy = deploy
        self.name = name
        self.keys = Keys(deploy.fleet)
        self.takes_setpoints = takes_setpoints
        self.session = None
        self.state = m.STATE_IDLE
        self.detail = ""
        self.seq = SeqTracker()
        self.last_setpoint_rx = math.nan  # monotonic [s]
        self.stops = 0
        self.last_stop: tuple[float, str] | None = None  # (monotonic time [s], reason)
        self.last_sent: tuple[float, ...] = ()
        self.last_clamped = False
        self._lock = threading.RLock()
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self._subs: list[Subscriber] = []
        self._pubs: list[Publisher] = []
        self._token = None
        self.runtime: AliveWatch | None = None
        self._status_stamps = Stamper()
        self._runtime_seen = 0

    # -- lifecycle ------------------------------------------------------------------------------------------------
    def connect(self) -> Driver:
        self._connect_hardware()
        try:
            self.session = open_session(self.deploy, self.name)
            self._status_pub = self._publisher(self._status_key(), m.DRIVER_STATUS, STATUS)
            self._declare()
            if self.takes_setpoints:
                self.runtime = AliveWatch(self.session, self.keys.alive_runtime, self._on_runtime)
                self._spawn(self._watchdog_loop, "watchdog")
            self._spawn(self._status_loop, "status")
            self._token = declare_token(self.session, self.keys.alive_driver(self.name))
        except BaseException:
            self.disconnect()
            raise
        log.info("%s connected (fleet %s)", self.name, self.deploy.fleet)
        return self

    def disconnect(self) -> None:
        self._closing.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        try:
            if self.takes_setpoints:
                self._stop("driver shutting down")
        finally:
            if self._token is not None:
                self._token.undeclare()
                self._token = None
            if self.runtime is not None:
                self.runtime.close()
                self.runtime = None
            for s in self._subs:
                s.close()
            for p in self._pubs:
                p.close()
            self._subs.clear()
            self._pubs.clear()
            if self.session is not None:
                self.session.close()
                self.session = None
            self._disconnect_hardware()

    def __enter__(self) -> Driver:
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def run_forever(self) -> None:
        """Block until :meth:`request_exit` (signal handlers call it)."""
        while not self._closing.wait(0.5):
            pass

    def request_exit(self, *_args) -> None:
        self._closing.set()

    # -- for subclasses -------------------------------------------------------------------------------------------
    def _connect_hardware(self) -> None:
        raise NotImplementedError

    def _disconnect_hardware(self) -> None:
        raise NotImplementedError

    def stop_hardware(self) -> None:
        """Command the hardware to stop now."""
        raise NotImplementedError

    def _declare(self) -> None:
        """Declare the driver's subscribers and publishers."""

    def _status_key(self) -> str:
        robot, _, part = self.name.partition("/")
        if part == "base":
            return self.keys.base_status(robot)
        if part == "arm":
            return self.keys.arm_status(robot)
        return self.keys.mocap_status

    def _publisher(self, key: str, msgtype: str, qos) -> Publisher:
        pub = Publisher(self.session, key, msgtype, qos)
        self._pubs.append(pub)
        return pub

    def _subscribe(self, key: str, msgtype: str, callback, validate=None) -> Subscriber:
        sub = Subscriber(self.session, key, msgtype, callback, validate)
        self._subs.append(sub)
        return sub

    def _spawn(self, target, what: str) -> None:
        t = threading.Thread(target=target, name=f"{self.name}-{what}", daemon=True)
        t.start()
        self._threads.append(t)

    def _record_sent(self, values: tuple[float, ...], clamped: bool) -> None:
        self.last_sent = tuple(float(v) for v in values)
        self.last_clamped = bool(clamped)

    @property
    def rejected(self) -> int:
        return sum(s.rejected for s in self._subs)

    @property
    def accepted(self) -> int:
        return sum(s.accepted for s in self._subs)

    # -- setpoints and the watchdog -------------------------------------------------------------------------------
    def _accept_setpoint(self, seq: int, t_rx: float) -> bool:
        """Book one decoded setpoint; False if it must not reach the hardware (no runtime, e-stop, old seq)."""
        with self._lock:
            if self.runtime is None or not self.runtime.alive:
                self.detail = "setpoint refused: runtime not alive"
                return False
            if self.runtime.appeared != self._runtime_seen:
                # a (re)started runtime counts its setpoints from 1 again
                self._runtime_seen = self.runtime.appeared
                self.seq = SeqTracker()
            if not self.seq.accept(seq):
                return False
            if self.state == m.STATE_ESTOP:
                return False
            self.last_setpoint_rx = t_rx
            if self.state != m.STATE_ACTIVE:
                log.info("%s active (setpoint %d)", self.name, seq)
            self.state = m.STATE_ACTIVE
            self.detail = ""
            return True

    def setpoint_age(self, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        return now - self.last_setpoint_rx if self.last_setpoint_rx == self.last_setpoint_rx else math.nan

    def check(self, now: float | None = None) -> None:
        """Stop the hardware if the setpoints went stale or the runtime is gone (the watchdog calls this)."""
        with self._lock:
            if self.state != m.STATE_ACTIVE:
                return
            if self.runtime is None or not self.runtime.alive:
                self._stop("runtime liveliness lost")
            elif self.setpoint_age(now) > self.deploy.safety.setpoint_timeout:
                self._stop(f"setpoints older than {self.deploy.safety.setpoint_timeout * 1000:.0f} ms")

    def _on_runtime(self, alive: bool) -> None:
        if not alive:
            self.check()

    def _stop(self, reason: str, state: int = m.STATE_STOPPED) -> None:
        with self._lock:
            was = self.state
            self.state = state if was != m.STATE_ESTOP else was
            self.detail = reason
            self.stops += 1
            self.last_stop = (time.monotonic(), reason)
            try:
                self.stop_hardware()
            except Exception as exc:  # keep the driver alive; the status says what failed
                self.state = m.STATE_FAULT
                self.detail = f"stop failed: {exc!r}"
                log.exception("%s: stop failed", self.name)
        if was == m.STATE_ACTIVE:
            log.warning("%s stopped: %s", self.name, reason)

    def _watchdog_loop(self) -> None:
        period = self.deploy.safety.watchdog_period
        while not self._closing.wait(period):
            self.check()

    # -- status ---------------------------------------------------------------------------------------------------
    def status(self) -> Any:
        st = self._status_stamps.next()
        with self._lock:
            return m.driver_status(
                st.seq, st.ns, self.name, self.state, setpoint_seq=self.seq.last, setpoint_age=self.setpoint_age(),
                accepted=self.accepted, rejected=self.rejected, lost=self.seq.lost,
                runtime_alive=bool(self.runtime and self.runtime.alive), sent=self.last_sent,
                clamped=self.last_clamped, detail=self.detail)

    def _status_loop(self) -> None:
        period = 1.0 / self.deploy.status_rate
        while not self._closing.wait(period):
            try:
                self._status_pub.put(self.status())
            except Exception:
                log.exception("%s: status not published", self.name)
