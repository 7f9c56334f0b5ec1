"""The programs of each phase, built from the situation, the chosen pair and its verified trajectory.

- approach: one base at a time to its grasp base position around the obstacles, the object and the other robot
  standing still (GCS in the R^2 regions, Ruckig: ``cograsp.runtime.mission.approach``);
- reach: both arms from home into the postures the planner tracked the transport from (``reach_postures``), on
  the straight joint-space path streamed as its tool poses (``joint_reach_program``), so that the arms lift and
  carry on the IK branch the planner verified; where that path is not clear, the tools from home to above their
  grasp points swinging about the arm's axis (cylindrical coordinates r, bearing, z, one synchronised Ruckig move);
- descend / lift / place: both tools straight up or down together;
- grip: the gripper commands held for ``close_time``;
- transport: the planner's chain timed by ``cograsp.runtime.timing.path_following.time_path`` (one s(t) for the whole
  formation), with each tool following its grasp point on the planned object pose;
- retreat: each base backs away from the placed object, one at a time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.arm import poses as arm_poses
from cograsp.runtime.geometry.rotations import matrix_quaternion
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.mission.config import MissionConfig, MotionLimits
from cograsp.runtime.mission.program import ArmTrack, BaseTrack, Program, hold_base
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.timing.limits import BASE_AXES, axis_limits
from cograsp.runtime.timing.path_following import TimedPath, time_path
from cograsp.runtime.timing.point_to_point import move
from cograsp.runtime.timing.verified import time_verified


class Assignment(NamedTuple):
    """Which robot does what: robot names in pair order, their grasp base positions (2, 2) [m], their grasp
    point indices (2,) on the object, and the base yaw [rad]."""

    robots: tuple[str, str]
    p_world_base: np.ndarray
    grasp_indices: tuple[int, int]
    base_yaw: float


def _limits(lim: MotionLimits, robots_max_speed: float, robots_max_accel: float, dofs: int):
    return axis_limits(min(lim.max_speed, robots_max_speed), min(lim.max_accel, robots_max_accel), lim.max_jerk,
                       dofs, allow_unlimited=False)


def base_limits(situation: Situation, lim: MotionLimits, dofs: int = 2):
    """Per-axis limits of one phase's base motion, capped by the robots config."""
    base = situation.robots.base
    return _limits(lim, base.max_speed, base.max_accel, dofs)


def approach_program(situation: Situation, robot: str, p_from: np.ndarray, p_to: np.ndarray, cfg: MissionConfig,
                     other: tuple[str, np.ndarray] | None = None, T_world_object: Pose2 | None = None,
                     budget=None) -> tuple[Program, object]:
    """``robot``'s base from ``p_from`` to ``p_to`` (2,) around the scene, the object and ``other`` = (name,
    position) standing still (``cograsp.runtime.mission.approach.plan_approach``: GCS in the R^2 regions, Ruckig)."""
    from cograsp.runtime.mission.approach import plan_approach

    plan = plan_approach(situation, p_from, p_to, other_base=None if other is None else other[1],
                         limits=base_limits(situation, cfg.approach), rate=cfg.rate, T_world_object=T_world_object,
                         robot=robot, other_name=other[0] if other else "the other robot", budget=budget)
    bases = {robot: BaseTrack(plan.p, plan.v)}
    if other is not None:
        bases[other[0]] = hold_base(other[1], len(plan.p))
    return Program(f"approach {robot}", cfg.rate, bases, {}), plan


def _cylindrical(p: np.ndarray) -> np.ndarray:
    return np.array([math.hypot(p[0], p[1]), math.atan2(p[1], p[0]), p[2]])


def _cartesian(c: np.ndarray) -> np.ndarray:
    return np.stack([c[:, 0] * np.cos(c[:, 1]), c[:, 0] * np.sin(c[:, 1]), c[:, 2]], axis=1)


def _arm_track(p: np.ndarray, gripper: float | np.ndarray = math.nan, n_arm: np.ndarray | None = None) -> ArmTrack:
    """Tool positions p (n, 3) with the grasp orientation at each (palm turned off the object when its outward
    normal ``n_arm`` (2,), arm base frame, is given)."""
    quat = np.array([matrix_quaternion(arm_poses.grasp_tool_rotation(x, n_arm)) for x in p])
    g = np.full(len(p), gripper, dtype=float) if np.ndim(gripper) == 0 else np.asarray(gripper, dtype=float)
    return ArmTrack(p, quat, g)


def arm_program(name: str, starts: dict[str, np.ndarray], goals: dict[str, np.ndarray], cfg: MissionConfig,
                gripper: float = math.nan, cylindrical: bool = False,
                normals: dict[str, np.ndarray] | None = None) -> Program:
    """Every arm in ``starts`` from its start to its goal tool position (3,) (arm base frame), synchronised by
    one progress u in [0, 1] timed by Ruckig: straight lines, or arcs about the arm's axis when ``cylindrical``
    (r, bearing and z linear in u). The progress limits are the tool limits over the longest path's length per
    unit u, so no tool goes faster than ``cfg.arm.max_speed`` (times the usage)."""
    robots = list(starts)
    a = cfg.arm
    paths, lengths = {}, []
    for r in robots:
        s, g = np.asarray(starts[r], dtype=float), np.asarray(goals[r], dtype=float)
        if cylindrical:
            cs, cg = _cylindrical(s), _cylindrical(g)
            cg[1] = cs[1] + math.remainder(cg[1] - cs[1], math.tau)  # the short way round
            d = cg - cs
            lengths.append(math.sqrt(d[0] ** 2 + (max(cs[0], cg[0]) * d[1]) ** 2 + d[2] ** 2))
            paths[r] = (cs, d)
        else:
            lengths.append(float(np.linalg.norm(g - s)))
            paths[r] = (s, g - s)
    L = max(max(lengths), 1e-6)
    lim = axis_limits(a.max_speed / L, a.max_accel / L, a.max_jerk / L, 1, allow_unlimited=False)
    u = move([0.0], [1.0], lim, rate=cfg.rate, usage=cfg.usage).q[:, :1]
    arms = {}
    for r in robots:
        base, delta = paths[r]
        q = base[None] + u * delta[None]
        arms[r] = _arm_track(_cartesian(q) if cylindrical else q, gripper, (normals or {}).get(r))
    return Program(name, cfg.rate, {}, arms)


#: [rad/s] the joint speed of a joint-path reach, a share of the arm's own limit: the links sweep no faster
#: than the tool moves on the mission's Cartesian moves
JOINT_REACH_SPEED = 0.25 * gen3lite.JOINT_SPEED
JOINT_PATH_SAMPLES = 200  # FK samples that measure a joint path's tool length
LINE_SAMPLES = 21         # IK samples from the planner's carry posture to a reach's tool target (5 mm apart at 10 cm)


def joint_reach_program(name: str, starts: dict[str, np.ndarray], goals: dict[str, np.ndarray], cfg: MissionConfig,
                        gripper: float = math.nan) -> Program:
    """Every arm in ``starts`` from its start to its goal joints (6,) [rad] on the straight joint-space path,
    synchronised by one progress u in [0, 1] timed by Ruckig, streamed as the tool poses of that path (forward
    kinematics): an arm that follows a dense pose stream by warm-started IK, as the twin and the Kortex reach do,
    ends in the goal posture, on the IK branch the planner verified, not on whichever branch a Cartesian move
    happens to leave it. The progress limits keep every tool under ``cfg.arm.max_speed`` (times the usage) and
    every joint under ``JOINT_REACH_SPEED``."""
    a = cfg.arm
    u_dense = np.linspace(0.0, 1.0, JOINT_PATH_SAMPLES)[:, None]
    tool_len, joint_len = [], []
    for r in starts:
        q0, q1 = np.asarray(starts[r], dtype=float), np.asarray(goals[r], dtype=float)
        p = gen3lite.dh_frames_batch(q0[None] + u_dense * (q1 - q0)[None])[:, -1, :3, 3]
        tool_len.append(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()))
        joint_len.append(float(np.abs(q1 - q0).max()))
    # progress per second: tool [m] over its length, joints [rad] over the largest turn
    scale = max(max(tool_len) / a.max_speed, max(joint_len) / JOINT_REACH_SPEED, 1e-6)
    lim = axis_limits(1.0 / scale, (a.max_accel / a.max_speed) / scale, (a.max_jerk / a.max_speed) / scale, 1,
                      allow_unlimited=False)
    u = move([0.0], [1.0], lim, rate=cfg.rate, usage=cfg.usage).q[:, :1]
    arms = {}
    for r in starts:
        q0, q1 = np.asarray(starts[r], dtype=float), np.asarray(goals[r], dtype=float)
        T = gen3lite.dh_frames_batch(q0[None] + u * (q1 - q0)[None])[:, -1]
        quat = np.array([matrix_quaternion(R) for R in T[:, :3, :3]])
        g = np.full(len(u), gripper, dtype=float)
        arms[r] = ArmTrack(T[:, :3, 3].copy(), quat, g)
    return Program(name, cfg.rate, {}, arms)


def reach_postures(check, plan, who: Assignment, tools: dict[str, np.ndarray], normals: dict[str, np.ndarray],
                   at: str = "start") -> tuple[dict[str, np.ndarray] | None, str]:
    """Where a joint path between home and the grasp takes each arm: ({robot: joints (6,) [rad]} at its tool
    position ``tools[robot]`` (3,) (arm base frame; the palm off the object's outward normal ``normals[robot]``),
    on the IK branch the planner tracked the transport of ``plan`` (a feasible PlanResult) on, "") when both exist
    and the straight joint path from the home posture keeps every link clear of the walls and tables; else (None,
    why). ``check``: the situation's ``ArmCheck`` (the planner's own, ``CooperativePlanner.arm``, keeps the cold
    starts it made). ``at``: ``start`` (the reach to the pre-grasp: ``ArmCheck.start_postures``) or ``end`` (back
    home from above the placed object: ``ArmCheck.end_postures``)."""
    from cograsp.runtime.arm.ik import track

    if at not in ("start", "end"):
        raise ValueError(f"at: {at!r} is not allowed (allowed: start, end)")
    branch = (check.start_postures if at == "start" else check.end_postures)(plan.formation, plan.chain)
    q_home = arm_poses.home_posture()
    u = np.linspace(0.0, 1.0, 41)[:, None]
    goals = {}
    for k, r in enumerate(who.robots):
        if not branch[k].ok:
            return None, f"{r}: no planner posture at the carry height at the transport's {at}"
        # from the planner's posture at the carry height along the straight line to the tool target (the
        # pre-grasp may lie 10 cm or more below the carry height), one branch all the way
        p_from = gen3lite.tool_pose(branch[k].q)[:3, 3]
        line = p_from[None] + np.linspace(0.0, 1.0, LINE_SAMPLES)[:, None] * (np.asarray(tools[r]) - p_from)[None]
        R = np.array([arm_poses.grasp_tool_rotation(x, normals[r]) for x in line])
        tr = track(line, R, branch[k].q)
        if not tr.ok[-1]:
            return None, (f"{r}: the tool target is {1000 * tr.position_error[-1]:.0f} mm off the planner's"
                          " branch")
        q_goal = tr.q[-1]
        gaps = check.posture_gaps(who.p_world_base[k], q_home[None] + u * (q_goal - q_home)[None])
        if gaps.min() < check.clearance:
            return None, (f"{r}: the joint path from home comes {1000 * gaps.min():.0f} mm from a wall or table"
                          f" (margin {1000 * check.clearance:.0f} mm)")
        goals[r] = q_goal
    return goals, ""


def grip_program(name: str, tools: dict[str, np.ndarray], gripper: float, cfg: MissionConfig,
                 normals: dict[str, np.ndarray] | None = None) -> Program:
    """Every arm in ``tools`` holds its tool position (3,) while the gripper goes to ``gripper`` (0 open, 1
    closed) for ``close_time``."""
    n = max(2, int(round(cfg.arm.close_time * cfg.rate)) + 1)
    arms = {r: _arm_track(np.repeat(np.asarray(p, dtype=float)[None], n, axis=0), gripper, (normals or {}).get(r))
            for r, p in tools.items()}
    return Program(name, cfg.rate, {}, arms)


def transport_limits(situation: Situation, cfg: MissionConfig):
    base = situation.robots.base
    v, a, j = np.full(7, math.inf), np.full(7, math.inf), np.full(7, math.inf)
    axes = list(BASE_AXES)
    v[axes] = min(cfg.transport.max_speed, base.max_speed)
    a[axes] = min(cfg.transport.max_accel, base.max_accel)
    j[axes] = cfg.transport.max_jerk
    return axis_limits(v, a, j, 7)


def grasp_points_world(situation: Situation, q_object: np.ndarray, grasp_indices, z: float) -> np.ndarray:
    """(n, 2, 3) the two grasp points along object poses q_object (n, 3) = (x, y, yaw), at height z [m]."""
    g = situation.object.grasp_points[list(grasp_indices)]  # (2, 2) object frame
    c, s = np.cos(q_object[:, 2]), np.sin(q_object[:, 2])
    out = np.empty((len(q_object), 2, 3))
    for k in range(2):
        out[:, k, 0] = q_object[:, 0] + c * g[k, 0] - s * g[k, 1]
        out[:, k, 1] = q_object[:, 1] + s * g[k, 0] + c * g[k, 1]
        out[:, k, 2] = z
    return out


def transport_program(situation: Situation, chain: Chain, who: Assignment, cfg: MissionConfig, formation=None,
                      carry: float | None = None) -> tuple[Program, TimedPath]:
    """Both bases along the planner's chain, each tool on its grasp point of the planned object pose.

    With the pair's ``formation`` the setpoints are timed by ``time_verified``: they pass the planner's own dense
    re-check before anything streams. Without it (tests of the frame maths) ``time_path`` alone."""
    limits = transport_limits(situation, cfg)
    if formation is not None:
        timed = time_verified(situation, formation, chain, limits, rate=cfg.rate, usage=cfg.usage).timed
    else:
        timed = time_path(chain, limits, rate=cfg.rate, usage=cfg.usage)
    q, dq = timed.q, timed.dq
    z = arm_poses.grasp_heights(situation).carry if carry is None else carry
    P = grasp_points_world(situation, q[:, 4:7], who.grasp_indices, z)
    n_obj = arm_poses.outward_normals(situation.object)[list(who.grasp_indices)]  # (2, 2) object frame
    mount = situation.robots.arm_mount
    bases, arms = {}, {}
    for k, r in enumerate(who.robots):
        pb, vb = q[:, 2 * k: 2 * k + 2], dq[:, 2 * k: 2 * k + 2]
        bases[r] = BaseTrack(pb, vb)
        c, sn = np.cos(q[:, 6]), np.sin(q[:, 6])
        n_world = np.stack([c * n_obj[k, 0] - sn * n_obj[k, 1], sn * n_obj[k, 0] + c * n_obj[k, 1]], axis=1)
        targets = [arm_poses.tool_target(pb[t], who.base_yaw, P[t, k], mount=mount, n_world_out=n_world[t])
                   for t in range(len(q))]
        arms[r] = ArmTrack(np.array([t.p_arm_tool for t in targets]), np.array([t.quat_arm_tool for t in targets]),
                           np.full(len(q), 1.0))
    return Program("transport", cfg.rate, bases, arms, object_xy=q[:, 4:6].copy()), timed


def retreat_program(situation: Situation, robot: str, p_base: np.ndarray, T_world_object: Pose2,
                    cfg: MissionConfig, other: tuple[str, np.ndarray], budget=None) -> tuple[Program, object]:
    """``robot``'s base backs ``cfg.retreat`` [m] away from the placed object
    (``cograsp.runtime.mission.approach.retreat``: directions turned away from straight back and shorter distances tried
    in a fixed order), ``other`` standing."""
    from cograsp.runtime.mission.approach import retreat

    plan = retreat(situation, p_base, T_world_object=T_world_object, other_base=other[1], distance=cfg.retreat,
                   limits=base_limits(situation, cfg.approach), rate=cfg.rate, robot=robot, budget=budget)
    bases = {robot: BaseTrack(plan.p, plan.v), other[0]: hold_base(other[1], len(plan.p))}
    return Program(f"retreat {robot}", cfg.rate, bases, {}), plan


def tool_at(situation: Situation, who: Assignment, k: int, T_world_object: Pose2, z: float) -> np.ndarray:
    """Robot k's tool position (3,) in its arm base frame at its grasp point on ``T_world_object``, height z."""
    q_obj = np.array([[T_world_object.x, T_world_object.y, T_world_object.yaw]])
    P = grasp_points_world(situation, q_obj, who.grasp_indices, z)[0, k]
    return arm_poses.tool_target(who.p_world_base[k], who.base_yaw, P, mount=situation.robots.arm_mount).p_arm_tool


def normal_at(situation: Situation, who: Assignment, k: int, T_world_object: Pose2) -> np.ndarray:
    """Robot k's grasp point's outward normal (2,) on ``T_world_object``, in its arm base frame."""
    n = arm_poses.outward_normals(situation.object)[who.grasp_indices[k]]
    a = T_world_object.yaw - who.base_yaw
    c, s = math.cos(a), math.sin(a)
    return np.array([c * n[0] - s * n[1], s * n[0] + c * n[1]])
