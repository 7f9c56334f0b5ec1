"""A simulated Dingo-O base together with its adapter, on the keys of ``cograsp driver dingo``.

The adapter part follows ``drivers/dingo.py`` rule for rule (the rules themselves are shared in
``cograsp.runtime.bus.limits`` and ``cograsp.runtime.bus.watchdog``): the newest ``BaseSetpoint`` of the robot, a
proportional loop closed on the *simulated mocap* pose of the base (noise and dropouts included; a pose older than
``safety.mocap_timeout`` means zero twists), the body-frame twist clamped per axis in speed and acceleration, and
on a stop a zero twist repeated ``STOP_REPEATS`` times. What it would send on ``<namespace>/cmd_vel`` goes to the
twin's own key ``twin/<robot>/base/cmd_vel`` instead (never to the real robot's bridge key).

The controller part stands for the Dingo's own velocity controller: it drops a command older than
``CONTROLLER_TIMEOUT`` (0.1 s, as Clearpath's), ramps the wheel velocity towards the command at the base's
acceleration limits (a stop too: the controller's limiter applies to braking), and halts at once under the
platform e-stop. The twin's bases keep the configured world yaw (docs/architecture.md), so a yaw rate is computed
and reported but not simulated.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np
import zenoh

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.limits import BaseTwist, MocapPose, TwistLimiter, pose_loop, validate_base_setpoint
from cograsp.runtime.bus.liveliness import OwnerWatch
from cograsp.runtime.bus.pubsub import SETPOINT
from cograsp.runtime.clock import WALL, Clock
from cograsp.sim_twin.backends.device import TwinDevice
from cograsp.sim_twin.world import BASE_FORCE, RobotHandles

STOP_REPEATS = 10          # zero twists after a stop, as drivers/dingo.py
CONTROLLER_TIMEOUT = 0.1   # [s] the Dingo controller drops commands older than this


class TwinBase(TwinDevice):
    """Robot ``robot``'s base in the twin; ``yaw`` [rad] is its constant world yaw."""

    def __init__(self, session: zenoh.Session, keys: Keys, deploy: DeployConfig, robot: str,
                 handles: RobotHandles, yaw: float, clock: Clock = WALL):
        s = deploy.safety
        self.robot = robot
        self.cfg = deploy.robot(robot).base
        self.mocap_timeout = s.mocap_timeout
        self.handles = handles
        self.yaw = yaw
        self.setpoint: Any = None
        self.pose: MocapPose | None = None
        self.estopped = False
        self._limiter = TwistLimiter(self.cfg)
        self._stop_repeats = 0
        self._cmd = BaseTwist(0.0, 0.0, 0.0)   # the controller's newest command ...
        self._t_cmd = -math.inf                # ... and when it arrived ([s] on the clock)
        self.v_body = np.zeros(3)              # the controller's output: vx, vy [m/s], wz [rad/s], body frame
        self.commands = 0
        super().__init__(session, keys, f"{robot}/base", keys.base_status(robot), s.setpoint_timeout,
                         s.watchdog_period, clock)
        self._cmd_vel = self._publisher(session, keys.twin_cmd_vel(robot), m.TWIST_STAMPED, SETPOINT)
        self._subscribe(session, keys.base_setpoint(robot), m.BASE_SETPOINT, self._on_setpoint,
                        partial(validate_base_setpoint, cfg=self.cfg), owner=self.runtime_owner)
        self.estop_owner = OwnerWatch(session, keys, "estop")  # as the Dingo driver: the e-stop's owners only
        self._subscribe(session, keys.estop, m.BOOL, self._on_estop, owner=self.estop_owner)

    # -- the adapter ------------------------------------------------------------------------------------------------
    def send_twist(self, vx: float, vy: float, wz: float, *, limit_accel: bool = True) -> BaseTwist:
        """"Publish" a body-frame twist after clamping (to the controller and the twin's cmd_vel key)."""
        with self.lock:
            now = self.clock.now()
            sent = self._limiter.limit(BaseTwist(float(vx), float(vy), float(wz)), now, limit_accel)
            self._cmd_vel.put(m.twist_stamped(self.clock.time_ns(), sent.vx, sent.vy, sent.wz))
            self._cmd, self._t_cmd = sent, now
            self.commands += 1
            self._record_sent((sent.vx, sent.vy, sent.wz), sent.clamped)
            return sent

    def _stop_device(self) -> None:
        self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
        self._stop_repeats = STOP_REPEATS

    def _on_setpoint(self, msg: Any, _key: str, t_rx: float) -> None:
        if self.watchdog.accept(msg, t_rx):
            self.setpoint = msg

    def _on_estop(self, msg: Any, _key: str, _t_rx: float) -> None:
        engaged = bool(msg.data)
        with self.lock:
            if engaged == self.estopped:
                return
            self.estopped = engaged  # the platform's e-stop first (the controller halts), then the zero twist
            self.watchdog.estop(engaged)

    def on_mocap(self, valid: bool, x: float, y: float, yaw: float, t_rx: float) -> None:
        """One simulated mocap sample of this base (an invalid one, or one with a non-finite number, leaves the last
        pose ageing, as the driver)."""
        if valid and m.all_finite(x, y, yaw):
            self.pose = MocapPose(x, y, yaw, t_rx)

    def step(self, now: float | None = None) -> BaseTwist | None:
        """One tick of the adapter's pose loop (at ``cfg.rate``); returns the twist sent, or None."""
        now = self.clock.now() if now is None else now
        with self.lock:
            if self.watchdog.state != m.STATE_ACTIVE:
                if self._stop_repeats > 0:
                    self._stop_repeats -= 1
                    return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
                return None
            pose, setpoint = self.pose, self.setpoint
            if pose is None or now - pose.t_rx > self.mocap_timeout:
                self.watchdog.detail = "no fresh mocap pose: holding still"
                return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
            self.watchdog.detail = ""
            cmd = pose_loop(setpoint, pose, self.cfg)
            if not m.all_finite(cmd.vx, cmd.vy, cmd.wz):  # as drivers/dingo.py: never drive on a NaN
                self.watchdog.detail = "non-finite pose-loop command: holding still"
                return self.send_twist(0.0, 0.0, 0.0, limit_accel=False)
            return self.send_twist(cmd.vx, cmd.vy, cmd.wz)

    # -- the Dingo's controller (sim thread) ----------------------------------------------------------------------
    def bind(self, pb, cid: int) -> None:
        """Drive the joints through the raw pybullet module ``pb`` on client ``cid`` (the hot loop skips the
        client wrapper)."""
        self._pb, self._cid = pb, cid

    def drive(self, now: float, dt: float) -> None:
        """Set the base joints' velocity for the next physics step of ``dt`` [s] (``now`` [s] on the clock)."""
        with self.lock:
            cmd, t_cmd, estop = self._cmd, self._t_cmd, self.estopped
        if estop:
            self.v_body[:] = 0.0
        else:
            target = (0.0, 0.0, 0.0) if now - t_cmd > CONTROLLER_TIMEOUT else (cmd.vx, cmd.vy, cmd.wz)
            limits = (self.cfg.max_accel, self.cfg.max_accel, self.cfg.max_yaw_accel)
            for k in range(3):
                step = limits[k] * dt
                self.v_body[k] += max(-step, min(step, target[k] - self.v_body[k]))
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        vx_w = c * self.v_body[0] - s * self.v_body[1]
        vy_w = s * self.v_body[0] + c * self.v_body[1]
        h, pb = self.handles, self._pb
        pb.setJointMotorControlArray(h.body, [h.base_x, h.base_y], pb.VELOCITY_CONTROL,
                                     targetVelocities=[vx_w, vy_w], forces=[BASE_FORCE, BASE_FORCE],
                                     physicsClientId=self._cid)
