"""Kinova Gen3-lite adapter: arm setpoints -> Kortex API calls (TCP port 10000, one session per connection).

``kortex_api`` is a wheel from Kinova, not on PyPI, and pins protobuf 3.20 (which onnx and onnxruntime do not
accept): install this adapter in its own virtual environment (docs/deploy.md) and run it as its own process. It is
imported only inside :func:`import_kortex`.

A Kortex ``TwistCommand`` never expires, so the watchdog's stop is ``Base.Stop()``; reach-pose targets go through
``ExecuteAction`` (sent again only when the target moves); the gripper takes a position 0..1.

Setpoints are taken only from the runtime's session (owner token), valid by
:func:`~cograsp.runtime.bus.limits.validate_arm_setpoint` (finite, in reach, within the limits) and fresh and new by
their stamps (the watchdog). The status carries the gripper's own feedback as ``grasp``
(:class:`~cograsp.runtime.bus.messages.GraspState`): after a close command, the measured finger position
(``GetMeasuredGripperMovement``) is read at the status rate; once it stops moving, fingers that closed to within
``GRIPPER_EMPTY_MARGIN`` of the command closed on nothing (``EMPTY``), fingers stopped short of it hold something
(``HOLDING``).
"""

from __future__ import annotations

import logging
import math
import os
import threading
from functools import partial
from types import SimpleNamespace
from typing import Any

from cograsp.drivers.base import Driver, DriverError
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.limits import (  # noqa: F401  (re-exported: the rules live in cograsp.runtime.bus)
    ArmTwist,
    clamp_arm_twist,
    clamp_gripper,
    pose_moved,
    validate_arm_setpoint,
)
from cograsp.runtime.geometry.rotations import quaternion_to_euler_deg as _quaternion_to_euler_deg

log = logging.getLogger(__name__)

INSTALL_NOTE = (
    "kortex_api is not installed. It is Kinova's wheel (not on PyPI) and needs protobuf 3.20: create a separate "
    "virtual environment for the arm adapter, then `pip install kortex_api-2.6.0.post3-py3-none-any.whl` (from "
    "Kinova's Kortex releases) and `pip install -e .[runtime]`; see docs/deploy.md")

POSE_RESEND = 1e-3  # [m] and [rad]: a reach-pose target that moved less than this is not sent again
GRIPPER_RESEND = 0.01
GRIPPER_CLOSED = 0.5   # a gripper command at or above this closes on a handle (as the twin's)
GRIPPER_SETTLED = 0.005  # measured position change between two status reads below which the fingers have stopped
GRIPPER_EMPTY_MARGIN = 0.03  # fingers stopped this close to the command met nothing (a handle stops them short)


def import_kortex() -> SimpleNamespace:
    """The parts of ``kortex_api`` the adapter uses, or :class:`DriverError` with the install note."""
    try:
        from kortex_api.autogen.client_stubs.BaseClientRpc import BaseClient
        from kortex_api.autogen.messages import Base_pb2, Session_pb2
        from kortex_api.RouterClient import RouterClient
        from kortex_api.SessionManager import SessionManager
        from kortex_api.TCPTransport import TCPTransport
    except ImportError as exc:
        raise DriverError(f"{INSTALL_NOTE} ({exc})") from None
    return SimpleNamespace(BaseClient=BaseClient, Base_pb2=Base_pb2, Session_pb2=Session_pb2,
                           RouterClient=RouterClient, SessionManager=SessionManager, TCPTransport=TCPTransport)


class KinovaDriver(Driver):
    """Gen3-lite arm of robot ``robot``."""

    def __init__(self, deploy: DeployConfig, robot: str):
        super().__init__(deploy, f"{robot}/arm")
        self.robot = robot
        self.cfg = deploy.robot(robot).arm
        self.k: SimpleNamespace | None = None
        self.base: Any = None
        self._transport = self._router = self._sessions = None
        self._last_pose: tuple[float, ...] | None = None
        self._last_gripper = math.nan
        self._measured_gripper = math.nan
        self._hw_lock = threading.Lock()  # Kortex calls from the bus thread and the watchdog never interleave

    # -- hardware -------------------------------------------------------------------------------------------------
    def _connect_hardware(self) -> None:
        self.k = import_kortex()
        creds = os.environ.get(self.cfg.credentials_env, "")
        user, sep, password = creds.partition(":")
        if not sep:
            raise DriverError(f"set {self.cfg.credentials_env}=user:password for the arm at {self.cfg.address}")
        k = self.k
        self._transport = k.TCPTransport()
        self._router = k.RouterClient(self._transport, k.RouterClient.basicErrorCallback)
        try:
            self._transport.connect(self.cfg.address, self.cfg.port)
        except Exception as exc:
            raise DriverError(f"cannot reach the Gen3-lite at {self.cfg.address}:{self.cfg.port}: {exc}") from exc
        info = k.Session_pb2.CreateSessionInfo()
        info.username, info.password = user, password
        info.session_inactivity_timeout = 10_000  # [ms]: the arm ends a session whose adapter went silent
        info.connection_inactivity_timeout = 2_000
        self._sessions = k.SessionManager(self._router)
        self._sessions.CreateSession(info)
        self.base = k.BaseClient(self._router)
        mode = k.Base_pb2.ServoingModeInformation()
        mode.servoing_mode = k.Base_pb2.SINGLE_LEVEL_SERVOING
        self.base.SetServoingMode(mode)
        log.info("%s: Kortex session open at %s:%d", self.name, self.cfg.address, self.cfg.port)

    def _disconnect_hardware(self) -> None:
        if self._sessions is not None:
            try:
                self._sessions.CloseSession()
            finally:
                self._sessions = None
        if self._transport is not None:
            self._transport.disconnect()
            self._transport = None

    def stop_hardware(self) -> None:
        if self.base is None:
            return
        with self._hw_lock:
            self.base.Stop()
            self._last_pose = None
        self._record_sent((0.0,) * 6, False)

    def _declare(self) -> None:
        self._subscribe(self.keys.arm_setpoint(self.robot), m.ARM_SETPOINT, self._on_setpoint,
                        partial(validate_arm_setpoint, cfg=self.cfg), owner=self.runtime_owner)

    # -- gripper feedback -----------------------------------------------------------------------------------------
    def measure_gripper(self) -> float:
        """The measured finger position 0 (open) .. 1 (closed), from Kortex."""
        k = self.k
        req = k.Base_pb2.GripperRequest()
        req.mode = k.Base_pb2.GRIPPER_POSITION
        with self._hw_lock:
            measure = self.base.GetMeasuredGripperMovement(req)
        return float(measure.finger[0].value) if len(measure.finger) else math.nan

    def grasp_state(self) -> m.GraspState:
        command = self._last_gripper
        if self.base is None or math.isnan(command):
            return m.GraspState.UNKNOWN
        if command < GRIPPER_CLOSED:
            self._measured_gripper = math.nan
            return m.GraspState.OPEN
        try:
            now = self.measure_gripper()
        except Exception as exc:
            log.warning("%s: gripper feedback unavailable: %r", self.name, exc)
            return m.GraspState.UNKNOWN
        before, self._measured_gripper = self._measured_gripper, now
        if not math.isfinite(now):
            return m.GraspState.UNKNOWN
        if not abs(now - before) < GRIPPER_SETTLED:  # still moving (or the first read since the close)
            return m.GraspState.CLOSING
        return m.GraspState.EMPTY if now >= command - GRIPPER_EMPTY_MARGIN else m.GraspState.HOLDING

    # -- commands -------------------------------------------------------------------------------------------------
    def send_twist(self, linear, angular) -> ArmTwist:
        """Send an end-effector twist (arm base frame) after clamping; returns what was sent."""
        sent = clamp_arm_twist(linear, angular, self.cfg)
        k = self.k
        cmd = k.Base_pb2.TwistCommand()
        cmd.reference_frame = k.Base_pb2.CARTESIAN_REFERENCE_FRAME_BASE
        cmd.duration = 0  # ignored by the arm: the watchdog's Stop() ends it
        tw = cmd.twist
        tw.linear_x, tw.linear_y, tw.linear_z = sent.linear
        # Kortex takes angular twist in deg/s
        tw.angular_x, tw.angular_y, tw.angular_z = (math.degrees(a) for a in sent.angular)
        with self._hw_lock:
            self.base.SendTwistCommand(cmd)
        self._record_sent(sent.linear + sent.angular, sent.clamped)
        return sent

    def send_pose(self, position, quaternion_xyzw) -> tuple[float, ...]:
        """Start a reach-pose action to ``position`` [m] / orientation (arm base frame); returns the Kortex pose
        (x, y, z [m], theta_x, theta_y, theta_z [deg]) sent."""
        k = self.k
        action = k.Base_pb2.Action()
        action.name = f"cograsp reach {self.robot}"
        action.application_data = ""
        target = action.reach_pose.target_pose
        target.x, target.y, target.z = (float(v) for v in position)
        target.theta_x, target.theta_y, target.theta_z = _quaternion_to_euler_deg(quaternion_xyzw)
        sent = (target.x, target.y, target.z, target.theta_x, target.theta_y, target.theta_z)
        with self._hw_lock:
            self.base.ExecuteAction(action)
            self._last_pose = sent
        self._record_sent(sent, False)
        return sent

    def send_gripper(self, position: float) -> float:
        """Move the gripper to ``position`` in [0, 1] (clamped); returns the position sent."""
        k = self.k
        value = clamp_gripper(position)
        cmd = k.Base_pb2.GripperCommand()
        cmd.mode = k.Base_pb2.GRIPPER_POSITION
        finger = cmd.gripper.finger.add()
        finger.finger_identifier = 1
        finger.value = value
        with self._hw_lock:
            self.base.SendGripperCommand(cmd)
            self._last_gripper = value
        return value

    def _on_setpoint(self, msg: Any, _key: str, t_rx: float) -> None:
        with self._lock:
            if not self._accept_setpoint(msg, t_rx):
                return
            if msg.mode == m.MODE_TWIST:
                t = msg.twist
                self.send_twist((t.linear.x, t.linear.y, t.linear.z), (t.angular.x, t.angular.y, t.angular.z))
            else:
                p = msg.pose
                pos = (p.position.x, p.position.y, p.position.z)
                quat = (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                target = pos + _quaternion_to_euler_deg(quat)
                if pose_moved(target, self._last_pose, POSE_RESEND):
                    self.send_pose(pos, quat)
            g = msg.gripper
            if not math.isnan(g) and not abs(min(1.0, max(0.0, g)) - self._last_gripper) < GRIPPER_RESEND:
                self.send_gripper(g)
