"""What the runtime hears on the bus: motion-capture poses, driver status, liveliness, e-stop.

One Zenoh session (role ``runtime``) holds the runtime's liveliness token and the owner token of the setpoints;
subscribers keep the newest pose of every mocap body (with its arrival time), the newest status of every driver,
and watch every driver's token. Everything is read under one lock, so the supervisor and the executive see one
consistent picture.

A mocap sample marked valid is checked as the Dingo driver checks it (finite, inside the workspace, a unit
quaternion, stamped within the receiver's window, newer than the body's last): a refused one is counted by kind
(``rejects``) and leaves the body marked not tracked, so the supervisor stops at once. A status is taken only from
the key of the driver it names.

Every arrival is timed on the clock the system is given (``cograsp.runtime.clock``): the wall clock on the robots, the
twin's simulated clock with ``cograsp run --sim-time``, whose follower (``cograsp.runtime.bus.sim_clock``) this system
then holds on its session.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.limits import stream_rejection, validate_mocap_body
from cograsp.runtime.bus.liveliness import AliveWatch, OwnerWatch, declare_runtime
from cograsp.runtime.bus.messages import Reject
from cograsp.runtime.bus.pubsub import Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower
from cograsp.runtime.bus.stamps import StreamOrder
from cograsp.runtime.clock import WALL, Clock, SimClock


class BodyPose(NamedTuple):
    """A mocap body's newest valid pose: position (3,) [m], yaw [rad], arrival ([s] on the clock); ``valid`` is False
    when the newest sample said the body is not tracked (the pose is then the last valid one)."""

    position: np.ndarray
    yaw: float
    t_rx: float
    valid: bool

    def age(self, now: float) -> float:
        return now - self.t_rx


class DriverReport(NamedTuple):
    """A driver's newest ``DriverStatus``: its state, why it last stopped, its gripper's feedback (arms), the detail
    for a person, ``sent``, and its arrival ([s] on the clock). Enumerated values this build does not know are kept
    as plain ints."""

    state: m.DriverState | int
    stop_reason: m.StopReason | int
    grasp: m.GraspState | int
    detail: str
    sent: tuple[float, ...]
    t_rx: float


def _enum(enum, value: int):
    try:
        return enum(value)
    except ValueError:
        return int(value)


class LiveSystem:
    """The runtime's view of the system, timed on ``clock``. ``close()`` ends it (and with it the runtime's token).
    On a :class:`~cograsp.runtime.clock.SimClock` it follows the twin's clock and takes part in lockstep, and waits
    (wall time) for the first clock message (``sim_clock.NoSimClock`` when none comes)."""

    def __init__(self, deploy: DeployConfig, role: str = "runtime",
                 on_alive_change: Callable[[str, bool], None] | None = None, clock: Clock = WALL):
        self.deploy = deploy
        self.clock = clock
        self.clock_follower: ClockFollower | None = None
        self.keys = Keys(deploy.fleet)
        self.lock = threading.Lock()
        self.poses: dict[str, BodyPose] = {}
        self.drivers: dict[str, DriverReport] = {}
        self._mocap_order: dict[str, StreamOrder] = {b: StreamOrder() for b in deploy.mocap.bodies}
        self._mocap_subs: dict[str, Subscriber] = {}
        self._status_subs: dict[str, Subscriber] = {}
        self.estop = False
        self._on_alive_change = on_alive_change
        self.session = open_session(deploy, role)
        self._subs: list[Subscriber] = []
        self._owners: list[OwnerWatch] = []
        self.watches: dict[str, AliveWatch] = {}
        try:
            if isinstance(clock, SimClock):
                self.clock_follower = ClockFollower(self.session, self.keys, clock)
            for body in deploy.mocap.bodies:
                sub = Subscriber(self.session, self.keys.mocap_body(body), m.MOCAP_BODY, self._on_mocap(body),
                                 clock=clock)
                self._mocap_subs[body] = sub
                self._subs.append(sub)
            for name in self.driver_names:
                key = self.keys.mocap_status if name == "mocap" else (
                    self.keys.base_status(name.split("/")[0]) if name.endswith("/base")
                    else self.keys.arm_status(name.split("/")[0]))
                sub = Subscriber(self.session, key, m.DRIVER_STATUS, self._on_status(name), clock=clock)
                self._status_subs[name] = sub
                self._subs.append(sub)
                self.watches[name] = AliveWatch(self.session, self.keys.alive_driver(name), self._alive(name),
                                                clock)
            # the e-stop and the mission's commands are taken from their owners' sessions only (owner tokens)
            self.estop_owner = OwnerWatch(self.session, self.keys, "estop")
            self.command_owner = OwnerWatch(self.session, self.keys, "command")
            self._owners = [self.estop_owner, self.command_owner]
            self._subs.append(Subscriber(self.session, self.keys.estop, m.BOOL, self._on_estop,
                                         owner=self.estop_owner, clock=clock))
            self.token = declare_runtime(self.session, self.keys)
            if self.clock_follower is not None:
                self.clock_follower.wait_started()
        except BaseException:
            self.close()
            raise

    @property
    def driver_names(self) -> list[str]:
        names = ["mocap"]
        for r in self.deploy.robots:
            names += [f"{r.name}/base", f"{r.name}/arm"]
        return names

    # -- Zenoh's threads --------------------------------------------------------------------------------------------
    def _on_mocap(self, body: str):
        def handle(msg: Any, _key: str, t_rx: float) -> None:
            with self.lock:
                why = validate_mocap_body(msg) or stream_rejection(
                    self._mocap_order[body], msg.seq, m.stamp_ns(msg.pose.header), self.clock.time_ns(),
                    "mocap sample")
                if why is not None:
                    self._mocap_subs[body].reject(why.kind, why.detail)
                    if body in self.poses:
                        self.poses[body] = self.poses[body]._replace(valid=False)
                    return
                if msg.valid:
                    p = msg.pose.pose
                    self.poses[body] = BodyPose(np.array([p.position.x, p.position.y, p.position.z]),
                                                m.quaternion_yaw(p.orientation), t_rx, True)
                elif body in self.poses:
                    self.poses[body] = self.poses[body]._replace(valid=False)
        return handle

    def _on_status(self, name: str):
        def handle(msg: Any, _key: str, t_rx: float) -> None:
            if msg.driver != name:
                self._status_subs[name].reject(Reject.MALFORMED, f"status of {msg.driver!r} on {name}'s key")
                return
            report = DriverReport(_enum(m.DriverState, msg.state), _enum(m.StopReason, msg.stop_reason),
                                  _enum(m.GraspState, msg.grasp), msg.detail, tuple(float(v) for v in msg.sent), t_rx)
            with self.lock:
                self.drivers[name] = report
        return handle

    def _alive(self, name: str):
        def handle(alive: bool) -> None:
            if self._on_alive_change is not None:
                self._on_alive_change(name, alive)
        return handle

    def _on_estop(self, msg: Any, _key: str, _t_rx: float) -> None:
        with self.lock:
            self.estop = bool(msg.data)

    # -- reading ----------------------------------------------------------------------------------------------------
    def pose(self, body: str) -> BodyPose | None:
        with self.lock:
            return self.poses.get(body)

    def status(self, driver: str) -> DriverReport | None:
        with self.lock:
            return self.drivers.get(driver)

    def status_since(self, driver: str) -> float:
        """Time [s] on the clock since which ``driver`` has been silent: its newest status's arrival, or, before its
        first status, when its token appeared."""
        with self.lock:
            st = self.drivers.get(driver)
        return st.t_rx if st is not None else self.watches[driver].since

    @property
    def rejects(self) -> Counter:
        """Mocap samples and status messages refused so far, by :class:`~cograsp.runtime.bus.messages.Reject` kind."""
        out: Counter = Counter()
        for s in self._subs:
            out.update(s.rejects)
        return out

    def alive(self, driver: str) -> bool:
        return self.watches[driver].alive

    def missing(self, now: float | None = None, max_age: float = math.inf) -> list[str]:
        """What keeps the system from being ready: drivers without a token, mocap bodies without a fresh valid
        pose (older than ``max_age`` [s])."""
        now = self.clock.now() if now is None else now
        out = [f"driver {n} not alive" for n in self.driver_names if not self.watches[n].alive]
        with self.lock:
            for body in self.deploy.mocap.bodies:
                p = self.poses.get(body)
                if p is None or not p.valid or p.age(now) > max_age:
                    out.append(f"no fresh mocap pose of {body}")
        return out

    def wait_ready(self, timeout: float, max_age: float, poll: float = 0.02) -> list[str]:
        """Block until nothing is missing or ``timeout`` [s] of the clock; returns what is still missing ([] when
        ready)."""
        t_end = self.clock.now() + timeout
        while True:
            missing = self.missing(max_age=max_age)
            if not missing or self.clock.now() >= t_end:
                return missing
            self.clock.sleep(poll)

    def close(self) -> None:
        token = getattr(self, "token", None)
        if token is not None:
            token.undeclare()
            self.token = None
        for w in self.watches.values():
            w.close()
        self.watches.clear()
        for s in self._subs:
            s.close()
        self._subs.clear()
        for o in self._owners:
            o.close()
        self._owners.clear()
        if self.clock_follower is not None:
            self.clock_follower.close()
            self.clock_follower = None
        if self.session is not None:
            self.session.close()
            self.session = None


