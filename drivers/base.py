"""The base class of every driver: bus connection, liveliness, status, and the setpoint watchdog.

The setpoint rules themselves (stop when setpoints are older than ``safety.setpoint_timeout`` or the runtime's
token disappears; refuse setpoints without a live runtime or under an e-stop) live in
:class:`cograsp.runtime.bus.watchdog.SetpointWatchdog`, so that the twin's backends follow exactly the same ones.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Any

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import OwnerWatch, declare_owner, declare_token
from cograsp.runtime.bus.pubsub import STATUS, Publisher, Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.bus.watchdog import SetpointWatchdog
from cograsp.runtime.errors import CograspError

log = logging.getLogger(__name__)


class DriverError(CograspError, RuntimeError):
    """A driver cannot run (SDK missing, hardware unreachable)."""


class Driver:
    """One driver process; use it as a context manager (``with DingoDriver(deploy, "robot1") as d: ...``).

    Subclasses implement ``_connect_hardware``, ``_disconnect_hardware``, ``stop_hardware`` and ``_declare``
    (their subscribers and publishers); setpoint handlers call :meth:`_accept_setpoint` first and send nothing when
    it says False. ``send_*`` methods return what was actually sent after clamping. Setpoint subscribers are given
    ``owner=self.runtime_owner``: only the session holding the runtime's owner token may command the device.
    ``rejects`` counts every payload refused, by kind, for the driver's whole life (the shutdown line reads it
    after the subscribers are closed).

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
        self.watchdog: SetpointWatchdog | None = None
        self.last_sent: tuple[float, ...] = ()
        self.last_clamped = False
        self._state = m.STATE_IDLE
        self._detail = ""
        self._lock = threading.RLock()
        self._closing = threading.Event()
        self._disconnected = False
        self._threads: list[threading.Thread] = []
        self._subs: list[Subscriber] = []
        self._pubs: list[Publisher] = []
        self._token = None
        self._owner_token = None
        self.runtime_owner: OwnerWatch | None = None
        self._owner_watches: list[OwnerWatch] = []
        self._closed_rejects: Counter = Counter()  # counts of subscribers already closed
        self._closed_accepted = 0
        self._status_stamps = Stamper()
        self._owner_role: str | None = None  # set by a driver that owns keys of a role (the mocap driver)

    # -- state: the watchdog's when there is one ------------------------------------------------------------------
    @property
    def state(self) -> int:
        return self.watchdog.state if self.watchdog else self._state

    @state.setter
    def state(self, value: int) -> None:
        if self.watchdog:
            self.watchdog.state = value
        else:
            self._state = value

    @property
    def detail(self) -> str:
        return self.watchdog.detail if self.watchdog else self._detail

    @detail.setter
    def detail(self, value: str) -> None:
        if self.watchdog:
            self.watchdog.detail = value
        else:
            self._detail = value

    @property
    def stops(self) -> int:
        return self.watchdog.stops if self.watchdog else 0

    @property
    def rejects(self) -> Counter:
        """Payloads refused so far, by :class:`~cograsp.runtime.bus.messages.Reject` kind (subscribers and watchdog)."""
        out = Counter(self._closed_rejects)
        for s in self._subs:
            out.update(s.rejects)
        if self.watchdog is not None:
            out.update(self.watchdog.rejects)
        return out

    @property
    def rejected(self) -> int:
        return sum(self.rejects.values())

    @property
    def accepted(self) -> int:
        """Payloads acted on (decoded, valid, and let through by the watchdog)."""
        refused = self.watchdog.rejected if self.watchdog is not None else 0
        return self._closed_accepted + sum(s.accepted for s in self._subs) - refused

    # -- lifecycle ------------------------------------------------------------------------------------------------
    def connect(self) -> Driver:
        self._connect_hardware()
        try:
            self.session = open_session(self.deploy, self.name)
            self._status_pub = self._publisher(self._status_key(), m.DRIVER_STATUS, STATUS)
            if self.takes_setpoints:
                s = self.deploy.safety
                self.runtime_owner = self._owner_watch("runtime")
                self.watchdog = SetpointWatchdog(self.session, self.keys, self.name, s.setpoint_timeout,
                                                 s.watchdog_period, self.stop_hardware, self._lock)
            if self._owner_role is not None:
                self._owner_token = declare_owner(self.session, self.keys, self._owner_role)
            self._declare()
            self._spawn(self._status_loop, "status")
            self._token = declare_token(self.session, self.keys.alive_driver(self.name))
        except BaseException:
            self.disconnect()
            raise
        log.info("%s connected (fleet %s)", self.name, self.deploy.fleet)
        return self

    def disconnect(self) -> None:
        """Stop the device and close everything; a second call does nothing (the counts stay readable)."""
        if self._disconnected:
            return
        self._disconnected = True
        self._closing.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        try:
            if self.watchdog is not None:
                self.watchdog.stop("driver shutting down", cause=m.StopReason.SHUTDOWN)
        finally:
            for t in (self._token, self._owner_token):
                if t is not None:
                    t.undeclare()
            self._token = self._owner_token = None
            if self.watchdog is not None:
                self.watchdog.close()
            for s in self._subs:
                s.close()
                self._closed_rejects.update(s.rejects)
                self._closed_accepted += s.accepted
            for p in self._pubs:
                p.close()
            self._subs.clear()
            self._pubs.clear()
            for w in self._owner_watches:
                w.close()
            self._owner_watches.clear()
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

    def _accept_setpoint(self, msg: Any, t_rx: float) -> bool:
        return self.watchdog is not None and self.watchdog.accept(msg, t_rx)

    def _stop(self, reason: str, state: int = m.STATE_STOPPED) -> None:
        self.watchdog.stop(reason, state)

    def _status_key(self) -> str:
        robot, _, part = self.name.partition("/")
        if part == "base":
            return self.keys.base_status(robot)
        if part == "arm":
            return self.keys.arm_status(robot)
        return self.keys.mocap_status

    def _owner_watch(self, role: str) -> OwnerWatch:
        """Who owns ``role``'s keys (closed with the driver)."""
        w = OwnerWatch(self.session, self.keys, role)
        self._owner_watches.append(w)
        return w

    def _publisher(self, key: str, msgtype: str, qos) -> Publisher:
        pub = Publisher(self.session, key, msgtype, qos)
        self._pubs.append(pub)
        return pub

    def _subscribe(self, key: str, msgtype: str, callback, validate=None, owner: OwnerWatch | None = None
                   ) -> Subscriber:
        sub = Subscriber(self.session, key, msgtype, callback, validate, owner=owner)
        self._subs.append(sub)
        return sub

    def _spawn(self, target, what: str) -> None:
        t = threading.Thread(target=target, name=f"{self.name}-{what}", daemon=True)
        t.start()
        self._threads.append(t)

    def _record_sent(self, values: tuple[float, ...], clamped: bool) -> None:
        self.last_sent = tuple(float(v) for v in values)
        self.last_clamped = bool(clamped)

    # -- status ---------------------------------------------------------------------------------------------------
    def grasp_state(self) -> m.GraspState:
        """What the gripper's feedback says (arm drivers); called from the status thread."""
        return m.GraspState.UNKNOWN

    def status(self) -> Any:
        grasp = self.grasp_state()
        st = self._status_stamps.next()
        with self._lock:
            extra = self.watchdog.status_fields() if self.watchdog else {}
            return m.driver_status(st.seq, st.ns, self.name, self.state, accepted=self.accepted,
                                   rejects=self.rejects, sent=self.last_sent, clamped=self.last_clamped,
                                   grasp=grasp, detail=self.detail, **extra)

    def _status_loop(self) -> None:
        period = 1.0 / self.deploy.status_rate
        while not self._closing.wait(period):
            try:
                self._status_pub.put(self.status())
            except Exception:
                log.exception("%s: status not published", self.name)
