"""Clearpath Dingo-O adapter: base setpoints (world frame) -> pose loop on motion capture -> ``cmd_vel``.

The adapter takes the newest ``BaseSetpoint`` of its robot (target pose and feed-forward velocity, world frame),
closes a proportional loop on the mocap pose of the base, turns the world velocity into the body frame and
publishes ``geometry_msgs/TwistStamped`` on ``<namespace>/cmd_vel`` (through zenoh-bridge-ros2dds), clamped per
axis to the base limits of the robots config (1.3 m/s, 1.0 m/s^2 in x and y; 4 rad/s, 2 rad/s^2 yaw). The
Dingo's controller drops commands older than 0.1 s, so a stop is a zero twist sent a few times and then silence.
An e-stop on ``cograsp/<fleet>/estop`` latches ``platform/emergency_stop`` until it is released; it is taken only
from a session holding an owner token of the ``estop`` role (``cograsp bus estop``).

What reaches ``cmd_vel`` is checked where it enters: setpoints only from the runtime's session (owner token),
valid by :func:`~cograsp.runtime.bus.limits.validate_base_setpoint` (finite, in the workspace, within the limits), fresh
and new by their stamps (the watchdog); mocap poses only from the mocap driver's session, valid by
:func:`~cograsp.runtime.bus.limits.validate_mocap_body` (a pose marked valid with a NaN is refused and counted, and the
last good pose ages as after an invalid sample), fresh and new by their stamps too.
"""

from __future__ import annotations

import logging
import threading
import time
from functools import partial
from typing import Any

from cograsp.drivers.base import Driver
from cograsp.runtime.bus import keys as bus_keys
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.limits import (  # noqa: F401  (re-exported: the rules live in cograsp.runtime.bus)
    BaseTwist,
    MocapPose,
    TwistLimiter,
    clamp_twist,
    pose_loop,
    stream_rejection,
    validate_base_setpoint,
    validate_mocap_body,
    wrap_angle,
)
from cograsp.runtime.bus.liveliness import OwnerWatch
from cograsp.runtime.bus.pubsub import ESTOP, SETPOINT, Publisher
from cograsp.runtime.bus.stamps import StreamOrder

log = logging.getLogger(__name__)

STOP_REPEATS = 10  # zero twists sent after a stop (0.2 s at 50 Hz), in case the bridge or DDS loses one


class DingoDriver(Driver):
    """Dingo-O base of robot ``robot`` (a name in the deploy config's ``robots``)."""

    def __init__(self, deploy: DeployConfig, robot: str):
        super().__init__(deploy, f"{robot}/base")
        self.robot = robot
        self.cfg = deploy.robot(robot).base
        self.setpoint: Any = None
        self.pose: MocapPose | None = None
        self.estopped = False
        self._limiter = TwistLimiter(self.cfg)
        self._stop_repeats = 0
        self._cmd_lock = threading.Lock()
        self._mocap_order = StreamOrder()
        self.mocap_owner: OwnerWatch | None = None

    # -- hardware: the ROS side through the bridge -------------------------------------------------------------------
    def _connect_hardware(self) -> None:
        pass  # the bridge is reached through the bus session

    def _declare(self) -> None:
        self._cmd_vel = Publisher(self.session, bus_keys.ros_cmd_vel(self.cfg.namespace), m.TWIST_STAMPED, SETPOINT)
        self._estop_pub = Publisher(self.session, bus_keys.ros_emergency_stop(self.cfg.namespace), m.BOOL, ESTOP)
        self._pubs += [self._cmd_vel, self._estop_pub]
        self.mocap_owner = self._owner_watch("mocap")
        self.estop_owner = self._owner_watch("estop")
        self._subscribe(self.keys.base_setpoint(self.robot), m.BASE_SETPOINT, self._on_setpoint,
                        partial(validate_base_setpoint, cfg=self.cfg), owner=self.runtime_owner)
        self._mocap_sub = self._subscribe(self.keys.mocap_body(self.cfg.mocap_body), m.MOCAP_BODY, self._on_mocap,
                                          validate_mocap_body, owner=self.mocap_owner)
        self._subscribe(self.keys.estop, m.BOOL, self._on_estop, owner=self.estop_owner)
        self._spawn(self._control_loop, "control")

    def _disconnect_hardware(self) -> None:
        pass  # the bridge is reached through the bus session

    def send_twist(self, vx: float, vy: float, wz: float, *, limit_accel: bool = True) -> BaseTwist:
        """Publish a body-frame twist on ``cmd_vel`` after clamping; returns what was actually sent."""
        with self._cmd_lock:
            sent = self._limiter.limit(BaseTwist(float(vx), float(vy), float(wz)), time.monotonic(), limit_accel)
            self._cmd_vel.put(m.twist_stamped(time.time_ns(), sent.vx, sent.vy, sent.wz))
            self._record_sent((sent.vx, sent.vy, sent.wz), sent.clamped)
            return sent

    def stop_hardware(self) -> None:
        if self.session is None:
            return
        self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
        self._stop_repeats = STOP_REPEATS

    def send_estop(self, engaged: bool) -> bool:
        """Set the Dingo's e-stop; returns what was sent."""
        self._estop_pub.put(m.bool_msg(engaged))
        return bool(engaged)

    # -- inputs ---------------------------------------------------------------------------------------------------
    def _on_setpoint(self, msg: Any, _key: str, t_rx: float) -> None:
        if self._accept_setpoint(msg, t_rx):
            self.setpoint = msg

    def _on_mocap(self, msg: Any, _key: str, t_rx: float) -> None:
        # An invalid (or refused) sample leaves the last valid pose in place, ageing: the loop steers on it for at
        # most safety.mocap_timeout, so a one-frame dropout does not jerk the base to a halt, a longer one stops it.
        with self._lock:
            why = stream_rejection(self._mocap_order, msg.seq, m.stamp_ns(msg.pose.header), time.time_ns(),
                                   "mocap sample")
            if why is not None:
                self._mocap_sub.reject(why.kind, why.detail)
                return
            if msg.valid:
                p = msg.pose.pose
                self.pose = MocapPose(p.position.x, p.position.y, m.quaternion_yaw(p.orientation), t_rx)

    def _on_estop(self, msg: Any, _key: str, _t_rx: float) -> None:
        engaged = bool(msg.data)
        with self._lock:
            if engaged == self.estopped:
                return
            if engaged:
                self.send_estop(True)  # the robot's own e-stop first, then the zero twist
            self.watchdog.estop(engaged)
            if not engaged:
                self.send_estop(False)
            self.estopped = engaged

    # -- the pose loop --------------------------------------------------------------------------------------------
    def step(self, now: float | None = None) -> BaseTwist | None:
        """One tick of the pose loop; returns the twist sent, or None if nothing was sent."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self.state != m.STATE_ACTIVE:
                if self._stop_repeats > 0:
                    self._stop_repeats -= 1
                    return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
                return None
            pose, setpoint = self.pose, self.setpoint
            if pose is None or now - pose.t_rx > self.deploy.safety.mocap_timeout:
                # blind: stop at once rather than coast down at the acceleration limit
                self.detail = "no fresh mocap pose: holding still"
                return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
            self.detail = ""
            cmd = pose_loop(setpoint, pose, self.cfg)
            if not m.all_finite(cmd.vx, cmd.vy, cmd.wz):  # cannot come from checked inputs; never drive on it
                self.detail = "non-finite pose-loop command: holding still"
                return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
            return self.send_twist(cmd.vx, cmd.vy, cmd.wz)

    def _control_loop(self) -> None:
        period = 1.0 / self.cfg.rate
        next_t = time.monotonic()
        while not self._closing.is_set():
            next_t += period
            try:
                self.step()
            except Exception:
                log.exception("%s: control step failed", self.name)
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (a stall): do not burst to catch up
                next_t = time.monotonic()
            elif delay > 0 and self._closing.wait(delay):
                break
