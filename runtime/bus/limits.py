"""What every device does with a setpoint before it moves: validation, clamping to the limits, the base pose loop.

Shared by the real drivers (``drivers/dingo.py``, ``drivers/kinova.py``) and the twin's backends
(``sim_twin/backends``), so that a setpoint moves the simulated robot exactly as it would move the real one.

Validation refuses (never clamps into motion) a setpoint or mocap pose with a non-finite number, a position outside
the workspace, or a command beyond ``LIMIT_MARGIN`` times the robot's limit: the runtime's programs are timed
within the limits, so such a value is a sender's fault, and clamping it would move the robot at full speed where
nobody planned. Commands between the limit and ``LIMIT_MARGIN`` times it are clamped to the limit.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import ArmDriverConfig, BaseDriverConfig
from cograsp.runtime.bus.messages import Reject, Rejection
from cograsp.runtime.bus.stamps import StreamOrder, stamp_age_fault
from cograsp.runtime.geometry.transforms import wrap_angle

#: [m] bound on |x|, |y|, |z| of a base target and of a mocap position (world frame): larger than any lab or map
#: of this project (tens of metres); a value beyond it is a unit error or a fault, never a place to drive to.
WORKSPACE_EXTENT = 100.0
#: [rad] bound on |yaw| of a base target (two turns: the runtime sends yaws near [-pi, pi]).
YAW_EXTENT = 4.0 * math.pi
#: commands above the limit by up to this factor are clamped to it; beyond it they are refused.
LIMIT_MARGIN = 3.0
#: [m] bound on the distance of an arm reach-pose target from the arm's base (the Gen3-lite reaches 0.76 m).
ARM_REACH_EXTENT = 1.0
#: a reach-pose quaternion whose norm is farther than this from 1 is refused (it is not a rotation).
QUATERNION_TOLERANCE = 0.01
#: gripper commands outside this range are refused (0 open .. 1 closed; up to one stroke beyond is clamped).
GRIPPER_EXTENT = (-1.0, 2.0)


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
        """What to send for ``cmd`` at monotonic time ``now`` [s]; a stop (``limit_accel`` False) goes as is.

        A non-finite command is sent as a zero twist (marked clamped): ``max(-b, min(b, nan))`` would give +b.
        """
        if not m.all_finite(cmd.vx, cmd.vy, cmd.wz):
            cmd, limit_accel = BaseTwist(0.0, 0.0, 0.0, True), False
        if limit_accel:
            dt = now - self._t_previous if self._t_previous == self._t_previous else 1.0 / self.cfg.rate
            sent = clamp_twist(cmd, self.previous, min(dt, 2.0 / self.cfg.rate), self.cfg)
        else:  # the base's own controller ramps it down
            sent = BaseTwist(cmd.vx, cmd.vy, cmd.wz, cmd.clamped)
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


def _non_finite(fields: dict[str, float]) -> Rejection | None:
    bad = [k for k, v in fields.items() if not math.isfinite(v)]
    return Rejection(Reject.NON_FINITE, f"{', '.join(bad)} not finite") if bad else None


def _beyond(name: str, value: float, bound: float, unit: str) -> Rejection | None:
    if abs(value) > bound:
        return Rejection(Reject.OUT_OF_BOUNDS, f"{name} = {value:g} {unit} is beyond {bound:g} {unit}")
    return None


def validate_base_setpoint(msg: Any, cfg: BaseDriverConfig) -> Rejection | None:
    """Why a ``BaseSetpoint`` must be refused, or None: every number finite, the target inside the workspace
    (``WORKSPACE_EXTENT``, ``YAW_EXTENT``), the feed-forward velocity within ``LIMIT_MARGIN`` times the base's limits
    (world-frame speed against the per-axis limit times sqrt(2), since the body axes may lie anywhere)."""
    why = _non_finite({"x": msg.x, "y": msg.y, "yaw": msg.yaw, "vx": msg.vx, "vy": msg.vy, "wz": msg.wz})
    return why or (_beyond("x", msg.x, WORKSPACE_EXTENT, "m") or _beyond("y", msg.y, WORKSPACE_EXTENT, "m")
                   or _beyond("yaw", msg.yaw, YAW_EXTENT, "rad")
                   or _beyond("|(vx, vy)|", math.hypot(msg.vx, msg.vy), LIMIT_MARGIN * math.sqrt(2) * cfg.max_speed,
                              "m/s")
                   or _beyond("wz", msg.wz, LIMIT_MARGIN * cfg.max_yaw_rate, "rad/s"))


def stream_rejection(order: StreamOrder, seq: int, ns: int, now_ns: int, what: str) -> Rejection | None:
    """Why a message of a stream (``seq``, stamp ``ns`` [ns]) must be refused by a receiver whose wall clock reads
    ``now_ns`` [ns], or None (and ``order`` books it): a stamp outside the window of
    :func:`~cograsp.runtime.bus.stamps.stamp_age_fault`, or not newer than the stream's last (``order``)."""
    fault = stamp_age_fault(ns, now_ns)
    if fault is not None:
        return Rejection(Reject.STAMP_OLD if fault == "old" else Reject.STAMP_FUTURE,
                         f"{what} stamped {(ns - now_ns) / 1e9:+.3f} s from this clock")
    if not order.accept(seq, ns, now_ns):
        return Rejection(Reject.REPLAY, f"{what} {seq} is not newer than the last one accepted")
    return None


def validate_mocap_body(msg: Any) -> Rejection | None:
    """Why a ``MocapBody`` marked valid must be refused, or None (an invalid sample carries a NaN pose by design):
    a finite position inside the workspace and a unit quaternion."""
    if not msg.valid:
        return None
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    why = _non_finite({"position.x": p.x, "position.y": p.y, "position.z": p.z, "orientation.x": q.x,
                       "orientation.y": q.y, "orientation.z": q.z, "orientation.w": q.w})
    if why:
        return why
    for name, v in (("position.x", p.x), ("position.y", p.y), ("position.z", p.z)):
        if abs(v) > WORKSPACE_EXTENT:
            return Rejection(Reject.OUT_OF_BOUNDS, f"{name} = {v:g} m is beyond {WORKSPACE_EXTENT:g} m")
    norm = math.hypot(q.x, q.y, q.z, q.w)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return Rejection(Reject.OUT_OF_BOUNDS, f"orientation has norm {norm:g}, not 1")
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


def validate_arm_setpoint(msg: Any, cfg: ArmDriverConfig) -> Rejection | None:
    """Why an ``ArmSetpoint`` must be refused, or None: a known mode; the twist finite and within ``LIMIT_MARGIN``
    times the end-effector limits; in pose mode, the target finite, within ``ARM_REACH_EXTENT`` of the arm's base,
    with a unit quaternion; the gripper NaN (leave it) or within ``GRIPPER_EXTENT``."""
    t, p = msg.twist, msg.pose
    if msg.mode not in (m.MODE_TWIST, m.MODE_POSE):
        return Rejection(Reject.MALFORMED, f"mode = {msg.mode} is neither MODE_TWIST nor MODE_POSE")
    why = _non_finite({"twist.linear.x": t.linear.x, "twist.linear.y": t.linear.y, "twist.linear.z": t.linear.z,
                       "twist.angular.x": t.angular.x, "twist.angular.y": t.angular.y,
                       "twist.angular.z": t.angular.z})
    if why:
        return why
    why = (_beyond("|twist.linear|", math.hypot(t.linear.x, t.linear.y, t.linear.z),
                   LIMIT_MARGIN * cfg.max_linear_speed, "m/s")
           or _beyond("|twist.angular|", math.hypot(t.angular.x, t.angular.y, t.angular.z),
                      LIMIT_MARGIN * cfg.max_angular_speed, "rad/s"))
    if why:
        return why
    if msg.mode == m.MODE_POSE:
        o = p.orientation
        why = _non_finite({"pose.position.x": p.position.x, "pose.position.y": p.position.y,
                           "pose.position.z": p.position.z, "pose.orientation.x": o.x, "pose.orientation.y": o.y,
                           "pose.orientation.z": o.z, "pose.orientation.w": o.w})
        if why:
            return why
        why = _beyond("|pose.position|", math.hypot(p.position.x, p.position.y, p.position.z),
                      ARM_REACH_EXTENT, "m")
        if why:
            return why
        norm = math.hypot(o.x, o.y, o.z, o.w)
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            return Rejection(Reject.OUT_OF_BOUNDS, f"pose.orientation has norm {norm:g}, not 1")
    g = msg.gripper
    if math.isinf(g):
        return Rejection(Reject.NON_FINITE, "gripper not finite")
    if not math.isnan(g) and not GRIPPER_EXTENT[0] <= g <= GRIPPER_EXTENT[1]:
        return Rejection(Reject.OUT_OF_BOUNDS, f"gripper = {g:g} is outside {GRIPPER_EXTENT[0]:g}..."
                         f"{GRIPPER_EXTENT[1]:g}")
    return None
