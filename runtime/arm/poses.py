"""Tool targets of the Gen3-lite arms for reach, grasp, lift, carry and place: what the mission sends as
``ArmSetpoint`` mode 1 (pose, arm base frame), what the planner's arm check and the twin follow, and the heights of
each phase.

Frames: the arm base frame sits at ``RobotsConfig.arm_mount`` in the base frame (x forward, y left, z up), so
``p_arm = R(base_yaw)^T (p_world - p_world_mount)``. The tool frame is the Gen3-lite's (DH frame 6, between the
finger pads): while grasping, its x axis points down, its approach axis z and closing axis y are horizontal.

The grasp element is a vertical handle, so the gripper may turn about it: its approach direction (the tool's
yaw) is ours to choose. :func:`grasp_tool_rotation` chooses the approach nearest the radial direction (the wrist
in line between the arm base and the grasp: the arm sticks out least beside the formation, which the planner does
not model) within ``APPROACH_CONE`` of the object's inward normal at the grasp point (the palm, 5.5-13 cm behind
the tool point and as tall as the object is thick, stays off the object), with the wrist within ``WRIST_BAND`` of
joint 1's axis (what the IK model reaches: 0.11-0.46 m). Without a normal it keeps the wrist ``WRIST_DISTANCE``
from the axis (a comfortable elbow over the whole reach band, blind to the object).

Heights (world z of the tool point, which is the grasp point's height, :func:`grasp_heights`):
- ``rest``: the object resting on its start table (it stands on its handles: ``ObjectConfig.rest_depth``);
- ``pre_grasp``: ``PRE_GRASP_CLEARANCE`` above rest: the open fingers come down onto the handle from there;
- ``carry``: the planner's grasp height (``ObjectConfig.grasp_height``), the height of the whole transport;
- ``place``: where the arms release the object at the goal: resting on the surface under the goal (a table of
  the scene whose footprint holds the goal point, else the floor) when the arms reach that low, else the lowest
  tool height they reach safely (``MIN_TOOL_HEIGHT`` above the mounting plate) and the object drops the rest
  (``drop`` [m]; 0 when it is set down). A release is only ever commanded at ``place``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm.gen3lite import WRIST_TO_TOOL
from cograsp.runtime.config.objects import HANDLE_LENGTH, ObjectConfig
from cograsp.runtime.config.robots import DEFAULT_ARM_MOUNT
from cograsp.runtime.geometry.rotations import matrix_quaternion, quaternion_matrix
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.scene.situation import Situation

#: [m] how far above where it rested the object is carried: one handle length (the mission's default ``arm.lift``,
#: and what the labels' and ``cograsp twin replay``'s replays carry it at)
CARRY_LIFT = HANDLE_LENGTH

WRIST_DISTANCE = 0.40        # [m] preferred horizontal distance of the wrist from joint 1's axis, no normal given
WRIST_BAND = (0.11, 0.46)    # [m] horizontal wrist distances the arm reaches at grasp heights (measured, IK model)
APPROACH_CONE = math.radians(30.0)  # approach at most this far from the inward normal: the palm stays off the object
PRE_GRASP_CLEARANCE = 0.08   # [m] above rest: the fingers (1.5 cm below the tool point) clear the handle's top
#: [m] above the mounting plate: the lowest tool height used. Measured on the twin's arm model at 0.45-0.65 m: at
#: 0.06 m every posture keeps its links 2.9 cm or more off the chassis; at 0.03 m the forward ones touch it
MIN_TOOL_HEIGHT = 0.07
#: the arms' home tool point (arm base frame [m]): 0.35 m in front of the base, above grasp height (the twin
#: starts its arms there)
HOME_TOOL = (0.35, 0.0, 0.45)
#: the default mount's height [m] (``RobotsConfig.arm_mount`` is the one to read when a situation is at hand)
ARM_BASE_HEIGHT = DEFAULT_ARM_MOUNT[2]


class ToolTarget(NamedTuple):
    """A reach-pose target, arm base frame.

    Attributes:
        p_arm_tool: (3,) tool point [m].
        quat_arm_tool: (4,) orientation (x, y, z, w).
    """

    p_arm_tool: np.ndarray
    quat_arm_tool: np.ndarray

    @property
    def R_arm_tool(self) -> np.ndarray:
        return quaternion_matrix(self.quat_arm_tool)


class GraspHeights(NamedTuple):
    """World heights [m] of the tool point (= grasp point) per phase; see the module docstring.

    Attributes:
        rest: grasp height of the object resting on its start table.
        pre_grasp: above rest by ``PRE_GRASP_CLEARANCE``.
        carry: the planner's grasp height (lift to it, transport at it).
        place: the release height at the goal.
        drop: how far the object falls after a release at ``place`` (0: set down on the surface).
        place_surface: name of the table the object is set on at the goal, or ``floor``.
    """

    rest: float
    pre_grasp: float
    carry: float
    place: float
    drop: float
    place_surface: str


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _offset_for(r: float, wrist: float) -> float:
    """|approach angle - bearing| [rad] that puts the wrist ``wrist`` [m] from the axis, grasp at ``r`` [m]."""
    L = WRIST_TO_TOOL
    c = (r * r + L * L - wrist ** 2) / (2.0 * r * L) if r > 1e-9 else 1.0
    return math.acos(min(max(c, -1.0), 1.0))


def approach_angle(p_arm_grasp: np.ndarray, n_arm_out: np.ndarray | None = None) -> float:
    """Direction [rad] in the arm base's xy plane of the tool's approach axis for a grasp at ``p_arm_grasp`` (3,)
    [m], given the object's outward normal ``n_arm_out`` (2,) at the grasp point (arm base frame) or None; see the
    module docstring. Continuous in both arguments while the inward normal stays within 90 degrees of the grasp's
    bearing (always, for a base outside the object)."""
    x, y = float(p_arm_grasp[0]), float(p_arm_grasp[1])
    r = math.hypot(x, y)
    bearing = math.atan2(y, x)
    if n_arm_out is None:
        return bearing + _offset_for(r, WRIST_DISTANCE)
    lo, hi = _offset_for(r, WRIST_BAND[0]), _offset_for(r, WRIST_BAND[1])
    inward = math.atan2(-float(n_arm_out[1]), -float(n_arm_out[0]))
    d_in = _wrap(inward - bearing)
    # as close to radial as the palm allows (the wrist in line between base and grasp: the arm sticks out least),
    # within APPROACH_CONE of the inward normal (the palm clear of the object), and the wrist within its band
    d = min(max(0.0, d_in - APPROACH_CONE), d_in + APPROACH_CONE)
    return bearing + math.copysign(min(max(abs(d), lo), hi), d)


def grasp_tool_rotation(p_arm_grasp: np.ndarray, n_arm_out: np.ndarray | None = None) -> np.ndarray:
    """(3, 3) ``R_arm_tool`` for a grasp at ``p_arm_grasp`` (3,) [m]: x down, approach along
    :func:`approach_angle`, closing axis horizontal (x = y cross z)."""
    psi = approach_angle(p_arm_grasp, n_arm_out)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[0.0, -s, c], [0.0, c, s], [-1.0, 0.0, 0.0]])


def grasp_tool_rotations(p_arm_grasp: np.ndarray, n_arm_out: np.ndarray) -> np.ndarray:
    """(n, 3, 3) :func:`grasp_tool_rotation` of n grasps at once: ``p_arm_grasp`` (n, 3) [m], outward normals
    ``n_arm_out`` (n, 2) (arm base frame). The same rule, written on arrays."""
    p = np.asarray(p_arm_grasp, dtype=float)
    nrm = np.asarray(n_arm_out, dtype=float)
    r = np.hypot(p[:, 0], p[:, 1])
    bearing = np.arctan2(p[:, 1], p[:, 0])
    L = WRIST_TO_TOOL

    def offset(wrist: float) -> np.ndarray:
        c = np.where(r > 1e-9, (r * r + L * L - wrist ** 2) / (2.0 * np.maximum(r, 1e-9) * L), 1.0)
        return np.arccos(np.clip(c, -1.0, 1.0))

    lo, hi = offset(WRIST_BAND[0]), offset(WRIST_BAND[1])
    inward = np.arctan2(-nrm[:, 1], -nrm[:, 0])
    d_in = (inward - bearing + math.pi) % (2.0 * math.pi) - math.pi
    d = np.minimum(np.maximum(0.0, d_in - APPROACH_CONE), d_in + APPROACH_CONE)
    psi = bearing + np.copysign(np.minimum(np.maximum(np.abs(d), lo), hi), d)
    c, s = np.cos(psi), np.sin(psi)
    R = np.zeros((len(p), 3, 3))
    R[:, 0, 1], R[:, 0, 2] = -s, c
    R[:, 1, 1], R[:, 1, 2] = c, s
    R[:, 2, 0] = -1.0
    return R


def arm_base_in_world(p_world_base: np.ndarray, base_yaw: float, mount) -> np.ndarray:
    """(3,) world position [m] of the arm base frame of a base at ``p_world_base`` (2,) with yaw ``base_yaw``
    [rad]; ``mount`` (3,) from ``RobotsConfig.arm_mount``."""
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    mx, my, mz = (float(v) for v in mount)
    return np.array([p_world_base[0] + c * mx - s * my, p_world_base[1] + s * mx + c * my, mz])


def to_arm_frame(p_world_base: np.ndarray, base_yaw: float, p_world: np.ndarray, mount) -> np.ndarray:
    """(3,) ``p_arm`` of a world point ``p_world`` (3,) [m]."""
    d = np.asarray(p_world, dtype=float) - arm_base_in_world(p_world_base, base_yaw, mount)
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


def tool_target(p_world_base: np.ndarray, base_yaw: float, p_world_grasp: np.ndarray, *,
                mount=DEFAULT_ARM_MOUNT, n_world_out: np.ndarray | None = None) -> ToolTarget:
    """The reach-pose target (arm base frame) that puts the tool on a grasp point ``p_world_grasp`` (3,) [m] from
    a base at ``p_world_base`` (2,) [m] with yaw ``base_yaw`` [rad]; ``n_world_out`` (2,): the object's outward
    normal there (world), which turns the palm away from the object (None: blind to the object, the wrist
``WRIST_DISTANCE`` from the axis); ``mount``: ``RobotsConfig.arm_mount``."""
    p_arm = to_arm_frame(p_world_base, base_yaw, p_world_grasp, mount)
    n_arm = None
    if n_world_out is not None:
        c, s = math.cos(base_yaw), math.sin(base_yaw)
        n_arm = np.array([c * n_world_out[0] + s * n_world_out[1], -s * n_world_out[0] + c * n_world_out[1]])
    return ToolTarget(p_arm, matrix_quaternion(grasp_tool_rotation(p_arm, n_arm)))


def outward_normals(obj: ObjectConfig) -> np.ndarray:
    """(g, 2) unit outward normals of the object outline at its grasp points, object frame: the normal of the
    edge a point lies on (the mean of both at a vertex; the nearest edge for a point just off the outline)."""
    v = np.asarray(obj.polygon, dtype=float)
    a, b = v, np.roll(v, -1, axis=0)
    e = b - a
    n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)  # CCW: right is out
    out = []
    for p in np.asarray(obj.grasp_points, dtype=float):
        s = np.clip(np.einsum("ij,ij->i", p - a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        d = np.linalg.norm(a + s[:, None] * e - p, axis=1)
        near = d <= d.min() + 1e-6
        m = n[near].sum(axis=0)
        out.append(m / np.linalg.norm(m))
    return np.array(out)


def grasp_targets(situation: Situation, T_world_object: Pose2, p_world_bases: np.ndarray,
                  grasp_indices: tuple[int, int], z: float, base_yaw: float | None = None
                  ) -> tuple[ToolTarget, ToolTarget]:
    """Both robots' tool targets for grasp points ``grasp_indices`` (robot 1, robot 2) of the object at
    ``T_world_object`` with its grasp points at height ``z`` [m]; bases at ``p_world_bases`` (2, 2) [m] with the
    configured yaw unless ``base_yaw`` [rad] is given."""
    obj, robots = situation.object, situation.robots
    yaw = robots.base.yaw if base_yaw is None else base_yaw
    idx = list(grasp_indices)
    p_world = T_world_object.apply(obj.grasp_points[idx])
    c, s = math.cos(T_world_object.yaw), math.sin(T_world_object.yaw)
    n_world = outward_normals(obj)[idx] @ np.array([[c, s], [-s, c]])
    out = tuple(tool_target(np.asarray(p_world_bases[r]), yaw, np.r_[p_world[r], z], mount=robots.arm_mount,
                            n_world_out=n_world[r]) for r in range(2))
    return out  # type: ignore[return-value]


def _table(situation: Situation, name: str):
    for o in situation.scene.obstacles:
        if o.name == name:
            return o
    raise KeyError(name)


def grasp_heights(situation: Situation) -> GraspHeights:
    """The phase heights of ``situation`` (see the module docstring)."""
    obj, scene = situation.object, situation.scene
    start = 0.0 if situation.start_table is None else _table(situation, situation.start_table).height
    rest = start + obj.rest_depth
    goal = np.asarray(situation.p_world_goal, dtype=float)[None]
    surface, name = 0.0, "floor"
    for o in scene.obstacles:
        if o.kind == "table" and bool(o.polygon.contains(goal)[0]) and o.height > surface:
            surface, name = o.height, o.name
    set_down = surface + obj.rest_depth
    lowest = situation.robots.arm_mount[2] + MIN_TOOL_HEIGHT
    place = max(set_down, lowest)
    return GraspHeights(rest=rest, pre_grasp=rest + PRE_GRASP_CLEARANCE, carry=obj.grasp_height, place=place,
                        drop=place - set_down, place_surface=name)


@functools.cache
def home_posture() -> np.ndarray:
    """(6,) [rad] the arm's joints at ``HOME_TOOL``, solved as the twin solves its start (a cold start, no
    object): what a robot waiting at its start place holds. Raises ValueError if the model does not reach it."""
    from cograsp.runtime.arm.ik import solve_cold

    p = np.asarray(HOME_TOOL, dtype=float)
    res = solve_cold(p, grasp_tool_rotation(p))
    if not res.ok:
        raise ValueError(f"the arm model does not reach its home tool point {HOME_TOOL}")
    q = np.array(res.q, dtype=float)
    q.setflags(write=False)
    return q
