"""The arms carry on the IK branch the planner verified: the reach takes them there on a joint path.

Procedural situation 48, pair (104, 211), as the mission runs it: reach, descend, close, lift and the first seconds
of the transport, each arm a twin arm (``TwinArm.detached``: its reach search and IK, its control ticks at 60 Hz
against 50 Hz pose setpoints). Reached along arcs about each arm's axis from home, robot 1 ended on another IK
branch than the planner's: its lift then needed a 3 s joint-space reach and its tool lagged 11 cm behind the
setpoints, which in the twin dragged the held object 20 cm and stopped the transport.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.arm import poses as arm_poses
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.mission import motions
from cograsp.runtime.planning.arm_check import ArmCheck

ROOT = Path(__file__).resolve().parents[1]
PAIR = (104, 211)


@cache
def mission_parts():
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.datasets import load_dataset

    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(48)
    cands = sample_grasp_candidates(situation)
    plan = CooperativePlanner(situation, cands).plan_pair(*PAIR)
    assert plan.feasible, plan.reason
    cfg = load_mission("default")
    who = motions.Assignment(("robot1", "robot2"), cands.p_world_base[list(PAIR)].copy(),
                             tuple(int(cands.grasp_index[k]) for k in PAIR), situation.robots.base.yaw)
    h = arm_poses.grasp_heights(situation)
    T = situation.T_world_object_start
    tools = {z: {r: motions.tool_at(situation, who, k, T, z) for k, r in enumerate(who.robots)}
             for z in (h.rest, h.rest + cfg.arm.pre_grasp, max(h.carry, h.rest + cfg.arm.lift))}
    normals = {r: motions.normal_at(situation, who, k, T) for k, r in enumerate(who.robots)}
    transport, _ = motions.transport_program(situation, plan.chain, who, cfg, formation=plan.formation,
                                             carry=max(h.carry, h.rest + cfg.arm.lift))
    return situation, cands, plan, cfg, who, h, tools, normals, transport


def follow(robot: str, programs, seconds_of_last: float = 3.0, q_start=None) -> dict[str, float]:
    """Each program's worst tool lag [m] of a detached twin arm (at ``q_start``, default home) fed its pose
    setpoints (the last program for ``seconds_of_last`` only)."""
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.limits import pose_moved
    from cograsp.runtime.geometry.rotations import quaternion_matrix, quaternion_to_euler_deg
    from cograsp.sim_twin.arm_ik import ArmIk
    from cograsp.sim_twin.backends.arm import POSE_RESEND, TwinArm

    q0 = arm_poses.home_posture() if q_start is None else q_start
    arm = TwinArm.detached(load_deploy("loopback").robot(robot).arm, ArmIk(), np.array(q0), name=robot)
    last, t_arm, t_start, lags = None, 0.0, 0.0, {}
    for k, prog in enumerate(programs):
        track = prog.arms[robot]
        n = len(track.p) if k < len(programs) - 1 else min(len(track.p), int(seconds_of_last * prog.rate))
        worst = 0.0
        for i in range(n):
            target = tuple(track.p[i]) + quaternion_to_euler_deg(tuple(track.quat[i]))
            if pose_moved(target, last, POSE_RESEND):
                arm.goal, last = (np.array(track.p[i]), quaternion_matrix(track.quat[i])), target
            while t_arm < t_start + (i + 1) / prog.rate:
                arm.control(1.0 / 60.0)
                t_arm += 1.0 / 60.0
            if i >= 5:  # a reach's first few ticks are its search
                worst = max(worst, float(np.linalg.norm(gen3lite.tool_pose(arm.q_to)[:3, 3] - track.p[i])))
        t_start += n / prog.rate
        lags[prog.name] = worst
    return lags


def programs_after(reach, cfg, h, tools, normals, transport):
    pre, rest, carry = h.rest + cfg.arm.pre_grasp, h.rest, max(h.carry, h.rest + cfg.arm.lift)
    return [reach,
            motions.arm_program("descend", tools[pre], tools[rest], cfg, gripper=0.0, normals=normals),
            motions.grip_program("close", tools[rest], 1.0, cfg, normals=normals),
            motions.arm_program("lift", tools[rest], tools[carry], cfg, gripper=1.0, normals=normals),
            transport]


def test_the_reach_brings_each_arm_onto_the_planners_branch_and_it_carries_without_lag():
    situation, cands, plan, cfg, who, h, tools, normals, transport = mission_parts()
    goals, why = motions.reach_postures(ArmCheck(situation, cands), plan, who, tools[h.rest + cfg.arm.pre_grasp],
                                        normals)
    assert goals is not None, why
    reach = motions.joint_reach_program("reach", {r: arm_poses.home_posture() for r in goals}, goals, cfg,
                                        gripper=0.0)
    # the stream starts at home and ends on the goal posture's tool pose
    for r in who.robots:
        np.testing.assert_allclose(reach.arms[r].p[0], arm_poses.HOME_TOOL, atol=2e-3)
        np.testing.assert_allclose(reach.arms[r].p[-1], tools[h.rest + cfg.arm.pre_grasp][r], atol=2e-3)
    for r in who.robots:
        lags = follow(r, programs_after(reach, cfg, h, tools, normals, transport))
        assert max(lags.values()) < 5e-3, (r, lags)


def test_an_arc_reach_from_home_leaves_robot_1_off_the_planners_branch():
    """The failure the joint-path reach removes, kept reproducible."""
    _, _, _, cfg, who, h, tools, normals, transport = mission_parts()
    home = {r: np.array(arm_poses.HOME_TOOL, dtype=float) for r in who.robots}
    arcs = motions.arm_program("reach", home, tools[h.rest + cfg.arm.pre_grasp], cfg, gripper=0.0,
                               cylindrical=True, normals=normals)
    lags = follow("robot1", programs_after(arcs, cfg, h, tools, normals, transport))
    assert lags["lift"] > 0.05 and lags["transport"] > 0.05, lags


def test_after_the_place_the_arms_go_home_on_a_joint_path_from_the_branch_they_carried_on():
    situation, cands, plan, cfg, who, h, _, _, transport = mission_parts()
    q_end = transport.bases[who.robots[0]].p[-1], transport.bases[who.robots[1]].p[-1]
    at_goal = who._replace(p_world_base=np.array(q_end))
    q_last = plan.chain.sample(2)[1][-1]
    T_end = Pose2(float(q_last[4]), float(q_last[5]), float(q_last[6]))
    tools = {z: {r: motions.tool_at(situation, at_goal, k, T_end, z) for k, r in enumerate(who.robots)}
             for z in (h.carry, h.rest + cfg.arm.pre_grasp)}
    normals = {r: motions.normal_at(situation, at_goal, k, T_end) for k, r in enumerate(who.robots)}
    check = ArmCheck(situation, cands)
    starts, why = motions.reach_postures(check, plan, at_goal, tools[h.rest + cfg.arm.pre_grasp], normals, at="end")
    assert starts is not None, why
    home = motions.joint_reach_program("home", starts, {r: arm_poses.home_posture() for r in starts}, cfg)
    ends = check.end_postures(plan.formation, plan.chain)
    for k, r in enumerate(who.robots):
        np.testing.assert_allclose(home.arms[r].p[-1], arm_poses.HOME_TOOL, atol=2e-3)
        clear = motions.arm_program("clear", {r: tools[h.carry][r]}, {r: tools[h.rest + cfg.arm.pre_grasp][r]}, cfg,
                                    normals=normals)
        lags = follow(r, [clear, home], seconds_of_last=60.0, q_start=ends[k].q)
        assert max(lags.values()) < 5e-3, (r, lags)
    with pytest.raises(ValueError, match="allowed: start, end"):
        motions.reach_postures(check, plan, at_goal, tools[h.carry], normals, at="middle")


def test_the_joint_reach_keeps_to_the_tool_and_joint_speed_limits():
    cfg = mission_parts()[3]
    q0 = np.array(arm_poses.home_posture())
    q1 = q0 + np.array([1.0, -0.5, 0.3, 0.0, 0.2, -0.4])
    prog = motions.joint_reach_program("reach", {"robot1": q0}, {"robot1": q1}, cfg)
    p = prog.arms["robot1"].p
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() * prog.rate <= cfg.arm.max_speed * cfg.usage * 1.02
    # the largest joint turn (1 rad) at most at JOINT_REACH_SPEED: the progress is a Ruckig move, never faster
    # than its peak
    assert (len(p) - 1) / prog.rate >= 1.0 / motions.JOINT_REACH_SPEED
    np.testing.assert_allclose(p[-1], gen3lite.tool_pose(q1)[:3, 3], atol=1e-9)
    with pytest.raises(KeyError):
        motions.joint_reach_program("reach", {"robot1": q0}, {}, cfg)


def test_a_pre_grasp_well_below_the_carry_height_is_reached_on_the_planners_branch():
    """Procedural situation 12, pair (95, 253): the pre-grasp lies 9 cm below the carry height (0.51 against
    0.60 m); one IK refinement from the carry posture missed it by 118 mm, a tracked line reaches it."""
    from cograsp.runtime.arm.ik import refine
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.arm_check import ArmCheck
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.datasets import load_dataset

    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(12)
    cands = sample_grasp_candidates(situation)
    pair = (95, 253)
    plan = CooperativePlanner(situation, cands).plan_pair(*pair)
    assert plan.feasible, plan.reason
    who = motions.Assignment(("robot1", "robot2"), cands.p_world_base[list(pair)].copy(),
                             tuple(int(cands.grasp_index[k]) for k in pair), situation.robots.base.yaw)
    h = arm_poses.grasp_heights(situation)
    assert h.carry - h.pre_grasp > 0.05
    T = situation.T_world_object_start
    tools = {r: motions.tool_at(situation, who, k, T, h.pre_grasp) for k, r in enumerate(who.robots)}
    normals = {r: motions.normal_at(situation, who, k, T) for k, r in enumerate(who.robots)}
    check = ArmCheck(situation, cands)
    goals, why = motions.reach_postures(check, plan, who, tools, normals)
    assert goals is not None, why
    starts = check.start_postures(plan.formation, plan.chain)
    misses = []
    for k, r in enumerate(who.robots):
        np.testing.assert_allclose(gen3lite.tool_pose(goals[r])[:3, 3], tools[r], atol=5e-3)
        misses.append(refine(starts[k].q, tools[r], arm_poses.grasp_tool_rotation(tools[r], normals[r])).ok)
    assert not all(misses)  # what a single refinement gives
