"""What every device does with a setpoint before it moves: validation, clamping to the limits, the base pose loop.

Shared by the real drivers (``drivers/dingo.py``, ``drivers/kinova.py``) and the twin's backends
(``sim_twin/backends``), so that a setpoint moves the simulated robot exactly as it would move the real one.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from runtime.bus import messages as m
from runtime.bus.deploy import ArmDriverConfig, BaseDriverConfig
from runtime.geometry.transforms import wrap_angle


class BaseTwist(NamedTuple):
    """A base velocity command in the body frame: vx, vy [m/s], wz [rad/s]; ``clamped``: a limit changed it."""

    vx: float
    vy: float
    wz: float
    clamped: bool = False


class MocapPose(NamedTuple):
    x: float
    y: float
    yaw: float
    t_rx: float  # monotonic arrival [s]


class ArmTwist(NamedTuple):
    """End-effector twist, arm base frame: linear [m/s] and angular [rad/s] (x, y, z); ``clamped``: limited."""

    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    clamped: bool = False


def _limit(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


def clamp_twist(cmd: BaseTwist, previous: BaseTwist, dt: float, cfg: BaseDriverConfig) -> BaseTwist:
    """``cmd`` limited per axis in speed and, relative to ``previous`` over ``dt`` [s], in acceleration."""
    out = []
    for value, prev, vmax, amax in ((cmd.vx, previous.vx, cfg.max_speed, cfg.max_accel),
                                    (cmd.vy, previous.vy, cfg.max_speed, cfg.max_accel),
                                    (cmd.wz, previous.wz, cfg.max_yaw_rate, cfg.max_yaw_accel)):
        v = _limit(value, vmax)
        v = prev + _limit(v - prev, amax * dt)
        out.append(v)
    clamped = any(abs(a - b) > 1e-12 for a, b in zip(out, (cmd.vx, cmd.vy, cmd.wz)))
    return BaseTwist(out[0], out[1], out[2], clamped)


class TwistLimiter:
    """Clamps successive base twists: speed per axis, and acceleration against the twist sent before."""

    def __init__(self, cfg: BaseDriverConfig):
        self.cfg = cfg
        self.previous = BaseTwist(0.0, 0.0, 0.0)
        self._t_previous = math.nan

    def limit(self, cmd: BaseTwist, now: float, limit_accel: bool = True) -> BaseTwist:
        """What to send for ``cmd`` at monotonic time ``now`` [s]; a stop (``limit_accel`` False) goes as is."""
        if limit_accel:
            dt = now - self._t_previous if self._t_previous == self._t_previous else 1.0 / self.cfg.rate
            sent = clamp_twist(cmd, self.previous, min(dt, 2.0 / self.cfg.rate), self.cfg)
        else:  # the base's own controller ramps it down
            sent = BaseTwist(cmd.vx, cmd.vy, cmd.wz, False)
        self.previous, self._t_previous = sent, now
        return sent


def pose_moved(target: tuple[float, ...], last: tuple[float, ...] | None, tolerance: float) -> bool:
    """Whether a reach-pose target (x, y, z [m], three Euler angles [deg]) differs from ``last`` by more than
    ``tolerance`` ([m] in position, [rad] in angle); True when there is no last target."""
    if last is None:
        return True
    return (max(abs(a - b) for a, b in zip(target[:3], last[:3])) > tolerance
            or max(abs(a - b) for a, b in zip(target[3:], last[3:])) > math.degrees(tolerance))


def pose_loop(setpoint: Any, pose: MocapPose, cfg: BaseDriverConfig) -> BaseTwist:
    """Body-frame twist that drives the base from ``pose`` to the ``BaseSetpoint`` (before clamping)."""
    vx_w = setpoint.vx + cfg.position_gain * (setpoint.x - pose.x)
    vy_w = setpoint.vy + cfg.position_gain * (setpoint.y - pose.y)
    wz = setpoint.wz + cfg.yaw_gain * wrap_angle(setpoint.yaw - pose.yaw)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return BaseTwist(c * vx_w + s * vy_w, -s * vx_w + c * vy_w, wz)


def validate_base_setpoint(msg: Any) -> str | None:
    """Why a ``BaseSetpoint`` must be rejected, or None."""
    if not m.all_finite(msg.x, msg.y, msg.yaw, msg.vx, msg.vy, msg.wz):
        return "non-finite"
    return None


def _scale_to_norm(v: tuple[float, ...], bound: float) -> tuple[tuple[float, ...], bool]:
    n = math.sqrt(sum(x * x for x in v))
    if n <= bound:
        return tuple(float(x) for x in v), False
    return tuple(float(x) * bound / n for x in v), True


def clamp_arm_twist(linear, angular, cfg: ArmDriverConfig) -> ArmTwist:
    """Scale each part to its norm limit (keeping the direction)."""
    lin, c1 = _scale_to_norm(tuple(linear), cfg.max_linear_speed)
    ang, c2 = _scale_to_norm(tuple(angular), cfg.max_angular_speed)
    return ArmTwist(lin, ang, c1 or c2)  # type: ignore[arg-type]


def clamp_gripper(position: float) -> float:
    """A gripper position in [0, 1] (0 open, 1 closed)."""
    return min(1.0, max(0.0, float(position)))


def quaternion_to_euler_deg(q) -> tuple[float, float, float]:
    """Kortex's theta_x, theta_y, theta_z [deg] (rotations about fixed x, then y, then z) of (x, y, z, w)."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def validate_arm_setpoint(msg: Any) -> str | None:
    """Why an ``ArmSetpoint`` must be rejected, or None."""
    t, p = msg.twist, msg.pose
    if msg.mode not in (m.MODE_TWIST, m.MODE_POSE):
        return "unknown mode"
    if not m.all_finite(t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z):
        return "non-finite"
    if msg.mode == m.MODE_POSE and not m.all_finite(p.position.x, p.position.y, p.position.z, p.orientation.x,
                                                    p.orientation.y, p.orientation.z, p.orientation.w):
        return "non-finite"
    if math.isinf(msg.gripper):
        return "non-finite"
    return None
