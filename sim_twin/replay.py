"""Replay validation (paper Fig. 6a): drive both robots and the held object along a planned trajectory in the twin
and report every contact that should not happen, with its time and the two bodies.

The trajectory gives q(t) = (x_r1, y_r1, x_r2, y_r2, x_o, y_o, yaw_o). At every control tick the bases get their
planned centres and the arms joint targets for their grasp point on the planned
object pose at grasp height: the planner's numpy IK (``cograsp.runtime.arm.ik``: at t = 0 the posture its arm check
starts from, then each tick as its arm check tracks the trajectory, ``cograsp.runtime.arm.ik.track_step``), PyBullet's
IK (``cograsp.sim_twin.arm_ik``) where that misses; between ticks the joint targets are interpolated and the physics
steps at ``physics_hz``. The object is not driven: two hinge grasps (``TwinWorld.grasp``) carry it, settled for
``SETTLE`` at the start pose before the clock runs.

Reported (first occurrence of each kind and pair of bodies; kinds and classifier shared with the live twin in
``cograsp.sim_twin.contacts``), checked after every physics step unless noted: ``base_obstacle``, ``arm_table``,
``arm_wall``, ``object_wall``, ``object_table``, ``robot_robot``, ``base_object``, ``arm_object`` (an arm link
touching the object, or a gripper touching it farther than ``GRASP_ALLOWANCE`` from its own grasp point: control
ticks), ``out_of_reach`` (the IK residual exceeds ``cograsp.runtime.arm.ik.POSITION_TOL`` or ``ANGLE_TOL``: the command
is reported, not clamped; control ticks), ``base_speed`` (a planned base speed above the configured limit: control
ticks) and ``outside_map`` (a base footprint or the object leaves the map bounds: control ticks). A replay is clean
when nothing is reported. The grippers turn about their handles as ``cograsp.runtime.arm.poses`` says: palm away
from the object where the wrist allows, as the mission commands them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.arm.ik import solve_cold, track_step
from cograsp.runtime.arm.poses import CARRY_LIFT, grasp_heights, grasp_tool_rotation, outward_normals
from cograsp.runtime.geometry.transforms import Pose2, rotation
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.scene.situation import Situation
from cograsp.sim_twin.arm_ik import ArmIk
from cograsp.sim_twin.contacts import (
    CONTACT_DEPTH_TOL,
    GRASP_ALLOWANCE,
    KINDS,
    Contact,
    ContactLog,
    gripper_object_contacts,
    step_contacts,
)
from cograsp.sim_twin.world import ARM_TORQUE, BASE_FORCE, PHYSICS_HZ, TwinWorld

CONTROL_HZ = 60.0          # arm IK and base targets; the Dingo-O's own controller runs at 50 Hz
SETTLE = 0.25              # [s] of physics at the start pose before the replay's clock runs (not checked)
REPLAY_SPEED_USAGE = 0.9   # of the bases' speed limit, as the mission streams its setpoints
__all__ = ["CONTACT_DEPTH_TOL", "CONTROL_HZ", "GRASP_ALLOWANCE", "KINDS", "Contact", "ReplayReport", "replay",
           "grasp_indices_of"]


class ReplayReport(NamedTuple):
    """Attributes:
        clean: nothing was reported.
        events: the first ``Contact`` of each (kind, body_a, body_b), in time order.
        duration: trajectory time replayed [s].
        physics_steps: steps taken.
        control_dt: control period [s] (the time resolution of tick checks).
        wall_time: seconds the replay took (without building the world).
        max_grasp_error: largest distance [m] between a gripper's tool point and its grasp element's centre.
    """

    clean: bool
    events: list[Contact]
    duration: float
    physics_steps: int
    control_dt: float
    wall_time: float
    max_grasp_error: float

    @property
    def first(self) -> Contact | None:
        return self.events[0] if self.events else None

    @property
    def real_time_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else float("inf")


class Trajectory:
    """Anything with ``duration`` [s] and ``at(t) -> (n, 7)``; a ``cograsp.runtime.planning.bezier.Chain`` is one."""

    duration: float

    def at(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - protocol
        raise NotImplementedError


def as_carried(situation: Situation, lift: float) -> Situation:
    """The situation with the object held where the mission carries it: at least ``lift`` [m] above its rest
    height (``cograsp.runtime.arm.poses.grasp_heights``; the mission's ``arm.lift``). A plan's transport starts
    after the lift, so its replay should too: held at the rest height, the handles touch the object's own table."""
    h = grasp_heights(situation)
    carry = max(h.carry, h.rest + float(lift))
    return dataclasses.replace(situation, object=dataclasses.replace(situation.object, grasp_height=carry))


def within_speed(chain: Chain, max_speed: float, usage: float = 0.9, per_segment: int = 20) -> Chain:
    """``chain`` slowed uniformly (longer segments) so that neither base exceeds ``usage * max_speed`` [m/s]:
    the planner's segment time is only a parameter of the path (the mission re-times it), while the replay checks
    the planned base speeds."""
    _, _, dq, _ = chain.sample(per_segment)
    fastest = max(float(np.linalg.norm(dq[:, 2 * r:2 * r + 2], axis=1).max()) for r in range(2))
    limit = usage * max_speed
    return chain if fastest <= limit else Chain(chain.control_points, chain.h * fastest / limit)


def as_replayed(situation: Situation, chain: Chain, lift: float = CARRY_LIFT,
                usage: float = REPLAY_SPEED_USAGE) -> tuple[Situation, Chain]:
    """(situation, chain) as the labels and ``cograsp twin replay`` replay a planned pair: the object carried
    ``lift`` [m] above its rest height (:func:`as_carried`), the chain slowed to ``usage`` of the bases' speed limit
    (:func:`within_speed`)."""
    return as_carried(situation, lift), within_speed(chain, situation.robots.base.max_speed, usage)


def grasp_indices_of(situation: Situation, p_object_grasp: np.ndarray) -> tuple[int, int]:
    """Indices in ``object.grasp_points`` of the two grasp points (2, 2) [m] of a pair (object frame)."""
    gp = situation.object.grasp_points
    out = []
    for p in np.asarray(p_object_grasp):
        d = np.linalg.norm(gp - p, axis=1)
        k = int(np.argmin(d))
        if d[k] > 1e-6:
            raise ValueError(f"({p[0]:.3f}, {p[1]:.3f}) is not a grasp point of {situation.object.name!r}")
        out.append(k)
    return out[0], out[1]


class _Recorder(ContactLog):
    def __init__(self, stop_at_first: bool):
        super().__init__()
        self.stop_at_first = stop_at_first

    @property
    def stop(self) -> bool:
        return self.stop_at_first and bool(self.first)


def replay(situation: Situation, trajectory, grasp_indices: tuple[int, int], *,
           physics_hz: float = PHYSICS_HZ, control_hz: float = CONTROL_HZ, duration: float | None = None,
           stop_at_first: bool = False, gui: bool = False,
           on_frame: Callable[[TwinWorld, float], None] | None = None, frame_hz: float = 10.0) -> ReplayReport:
    """Replay ``trajectory`` (``at(t)``, ``duration``) with robot 1 holding grasp point ``grasp_indices[0]`` and
    robot 2 ``grasp_indices[1]``; see the module docstring. ``duration`` cuts the replay short [s];
    ``stop_at_first`` returns at the first report (labelling needs no more); ``on_frame(world, t)`` is called
    ``frame_hz`` times per trajectory second (rendering)."""
    with TwinWorld(situation, gui=gui, physics_hz=physics_hz) as world:
        return _replay(world, trajectory, grasp_indices, control_hz, duration, stop_at_first, on_frame, frame_hz)


def _replay(world: TwinWorld, trajectory, grasp_indices, control_hz, duration, stop_at_first, on_frame,
            frame_hz) -> ReplayReport:
    situation = world.situation
    p, pb = world.p, world.pb
    cid = world.client_id  # hot loop: raw module calls
    obj = situation.object
    base_cfg = situation.robots.base
    T_end = float(trajectory.duration if duration is None else min(duration, trajectory.duration))
    substeps = max(1, int(round((1.0 / control_hz) / world.dt)))
    control_dt = substeps * world.dt
    n_ticks = int(math.ceil(T_end / control_dt - 1e-9))
    frame_every = max(1, int(round(1.0 / (frame_hz * world.dt)))) if on_frame else 0
    rec = _Recorder(stop_at_first)
    ik = ArmIk()
    p_object_grasp = obj.grasp_points[list(grasp_indices)]
    n_object_out = outward_normals(obj)[list(grasp_indices)]
    R_base = np.array([[math.cos(base_cfg.yaw), -math.sin(base_cfg.yaw)],
                       [math.sin(base_cfg.yaw), math.cos(base_cfg.yaw)]])
    half = 0.5 * np.array(base_cfg.footprint)
    lower, upper = situation.scene.lower, situation.scene.upper

    branch: list[tuple[np.ndarray, float, float] | None] = [None, None]   # start posture, start and last bearing

    def targets(t: float, q_seed: list[np.ndarray | None], turns=((0.0, 0.0), (0.0, 0.0))
                ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Planned configuration at t and the arm joint targets; reports what the arms cannot reach."""
        q = np.asarray(trajectory.at(np.array([t]))[0], dtype=float)
        T = Pose2(q[4], q[5], q[6])
        p_grasp = T.apply(p_object_grasp)
        n_grasp = n_object_out @ rotation(T.yaw).T
        arms = []
        for r in range(2):
            p_arm, _ = world.arm_base_in_world(q[2 * r:2 * r + 2])
            rel = np.r_[R_base.T @ (p_grasp[r] - p_arm[:2]), obj.grasp_height - p_arm[2]]
            n_arm = R_base.T @ n_grasp[r]
            R_tool = grasp_tool_rotation(rel, n_arm)
            bearing = math.atan2(rel[1], rel[0])
            if q_seed[r] is None:
                # the start posture the planner's arm check chose (one rule for both); the twin's own cold start
                # only where that misses
                res = solve_cold(rel, R_tool, turns[r])
                if not res.ok:
                    res = ik.solve_grasp(rel, None, n_arm, turns[r])
                branch[r] = (res.q.copy(), bearing, bearing)
            else:
                # as the planner's arm check tracks it (``cograsp.runtime.arm.ik.track``): from the start posture with
                # joint 1 turned by the bearing's change, else from the last tick's; PyBullet's IK where both miss
                q_start, b_start, b_last = branch[r]
                b_now = b_last + math.remainder(bearing - b_last, math.tau)
                branch[r] = (q_start, b_start, b_now)
                res = track_step(q_start, b_now - b_start, q_seed[r], rel, R_tool)
                if not res.ok:
                    res = ik.solve_grasp(rel, q_seed[r], n_arm, turns[r])
            if not res.ok and q_seed[r] is not None:
                # another posture counts only if the joints get there within one tick at their speed limit: a
                # jump (joint 1 swinging round from its limit) is not a motion the arm can make
                cold = ik.solve_grasp(rel, None, n_arm)
                if cold.ok and float(np.max(np.abs(cold.q - q_seed[r]))) <= 1.5 * gen3lite.JOINT_SPEED * control_dt:
                    res = cold
            if not res.ok:
                rec.add(t, "out_of_reach", f"robot{r + 1}.tool", f"object.grasp_{grasp_indices[r]}",
                        (*p_grasp[r], obj.grasp_height), res.position_error)
            arms.append(res.q)
        return q, arms

    t0_wall = time.perf_counter()
    q_now, arms_now = targets(0.0, [None, None], _bearing_turns(world, trajectory, p_object_grasp, T_end))
    for r, robot in enumerate(world.robots):
        world.set_robot(robot, q_now[2 * r:2 * r + 2], arms_now[r])
    world.set_object(q_now[4], q_now[5], q_now[6])
    for r, robot in enumerate(world.robots):
        world.grasp(robot, grasp_indices[r])
    joints = [[robot.base_x, robot.base_y, *robot.arm] for robot in world.robots]
    # fingers close on the handles and stay there
    for robot in world.robots:
        for j in robot.fingers:
            p.setJointMotorControl2(robot.body, j, pb.POSITION_CONTROL, targetPosition=0.015, force=20.0)
    forces = [BASE_FORCE, BASE_FORCE] + [ARM_TORQUE] * 6
    # the world starts teleported: let the held object settle into its grasps at the start pose before the clock
    # runs (a heavy panel's far corner dips ~2 cm in the first 50 ms while the motors and hinges take its weight;
    # lifted by real arms it never would); what stays bent after SETTLE is checked like everything else
    for _ in range(int(round(SETTLE / world.dt))):
        for r, robot in enumerate(world.robots):
            pb.setJointMotorControlArray(robot.body, joints[r], pb.POSITION_CONTROL,
                                         targetPositions=list(np.r_[q_now[2 * r:2 * r + 2], arms_now[r]]),
                                         forces=forces, physicsClientId=cid)
        pb.stepSimulation(physicsClientId=cid)
    steps = 0
    max_grasp_error = 0.0
    robot_of = {robot.body: robot for robot in world.robots}
    for k in range(n_ticks):
        t_k = k * control_dt
        t_next = min((k + 1) * control_dt, T_end)
        q_next, arms_next = targets(t_next, arms_now)
        for r in range(2):
            speed = float(np.linalg.norm(q_next[2 * r:2 * r + 2] - q_now[2 * r:2 * r + 2])) / control_dt
            if speed > base_cfg.max_speed * (1 + 1e-3):
                rec.add(t_next, "base_speed", f"robot{r + 1}.base", "limit", (*q_next[2 * r:2 * r + 2], 0.0), speed)
        start = [np.r_[q_now[2 * r:2 * r + 2], arms_now[r]] for r in range(2)]
        goal = [np.r_[q_next[2 * r:2 * r + 2], arms_next[r]] for r in range(2)]
        vel = [(g - s) / control_dt for s, g in zip(start, goal)]
        for s in range(1, substeps + 1):
            a = s / substeps
            for r, robot in enumerate(world.robots):
                pb.setJointMotorControlArray(robot.body, joints[r], pb.POSITION_CONTROL,
                                             targetPositions=list(start[r] + a * (goal[r] - start[r])),
                                             targetVelocities=list(vel[r]), forces=forces, physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            steps += 1
            t = t_k + a * control_dt
            for kind, na, nb, pos, depth, _, _ in step_contacts(world, robot_of):
                rec.add(t, kind, na, nb, pos, depth)
            if frame_every and steps % frame_every == 0:
                on_frame(world, t)
            if rec.stop:
                break
        q_now, arms_now = q_next, arms_next
        # tick checks: grippers against the object away from their grasp, the map bounds, the hold itself
        for r, robot in enumerate(world.robots):
            p_tool = np.array(p.getLinkState(robot.body, robot.tool)[4])
            p_elem = np.array(p.getLinkState(world.object, world.grasp_links[grasp_indices[r]])[4])
            max_grasp_error = max(max_grasp_error, float(np.linalg.norm(p_tool - p_elem)))
            for na, nb, pos, depth in gripper_object_contacts(world, robot, [p_elem]):
                rec.add(t_next, "arm_object", na, nb, pos, depth)
            xy = np.array([p.getJointState(robot.body, robot.base_x)[0], p.getJointState(robot.body, robot.base_y)[0]])
            corners = xy + np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)]) * half @ R_base.T
            out = max(float(np.max(lower - corners)), float(np.max(corners - upper)))
            if out > CONTACT_DEPTH_TOL:
                rec.add(t_next, "outside_map", f"robot{r + 1}.base", "map_bounds", (*xy, 0.0), out)
        lo3, hi3 = _object_aabb(world)
        out = max(float(np.max(lower - lo3[:2])), float(np.max(hi3[:2] - upper)))
        if out > CONTACT_DEPTH_TOL:
            rec.add(t_next, "outside_map", "object", "map_bounds", (*(0.5 * (lo3 + hi3))[:2], 0.0), out)
        if rec.stop:
            break
    wall = time.perf_counter() - t0_wall
    ik.close()
    events = rec.events()
    return ReplayReport(not events, events, min(steps * world.dt, T_end), steps, control_dt, wall, max_grasp_error)


def _bearing_turns(world: TwinWorld, trajectory, p_object_grasp: np.ndarray, T_end: float
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Per robot, (min, max) change [rad] of its grasp point's bearing from its arm base over the trajectory
    (sampled at 20 Hz): the cold-start IK keeps joint 1 clear of its limits over it."""
    t = np.linspace(0.0, T_end, max(2, int(math.ceil(T_end * 20.0)) + 1))
    q = np.asarray(trajectory.at(t), dtype=float)
    c, s = np.cos(q[:, 6]), np.sin(q[:, 6])
    yaw = world.situation.robots.base.yaw
    out = []
    for r in range(2):
        gx = q[:, 4] + c * p_object_grasp[r, 0] - s * p_object_grasp[r, 1]
        gy = q[:, 5] + s * p_object_grasp[r, 0] + c * p_object_grasp[r, 1]
        arm = np.array([world.arm_base_in_world(q[k, 2 * r:2 * r + 2])[0][:2] for k in range(len(t))])
        b = np.unwrap(np.arctan2(gy - arm[:, 1], gx - arm[:, 0]) - yaw)
        out.append((float(np.min(b - b[0])), float(np.max(b - b[0]))))
    return out[0], out[1]


def _object_aabb(world: TwinWorld) -> tuple[np.ndarray, np.ndarray]:
    p = world.p
    los, his = [], []
    for link in range(-1, p.getNumJoints(world.object)):
        lo, hi = p.getAABB(world.object, link)
        los.append(lo)
        his.append(hi)
    return np.min(los, axis=0), np.max(his, axis=0)
