"""The planner's arm check and the fast judge: a link placed inside a wall is found, a clear carry passes, a tool
taken out of reach is found; the fast judge never calls a pair feasible that a denser re-check rejects; work shared
across a situation's pairs gives the labels that planning pair by pair gives."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cograsp.runtime.arm.gen3lite import dh_frames_batch
from cograsp.runtime.arm.links import SPHERES, link_spheres
from cograsp.runtime.config.scenes import Obstacle
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.arm_check import ArmCheck, arm_samples
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.planner import CooperativePlanner, PlannerOptions
from cograsp.runtime.planning.recheck import check_at
from cograsp.runtime.scene.tasks import load_task

FAST = PlannerOptions(use_cache=False, regions=False)


@pytest.fixture(scope="module")
def fast_labels():
    """The default task's pairs, a seeded sample of them labelled by the fast judge in one planner."""
    situation = load_task("configs/tasks/default.yaml").situation
    candidates = sample_grasp_candidates(situation)
    planner = CooperativePlanner(situation, candidates, FAST)
    pairs = planner.all_pairs()
    order = np.random.default_rng(4).permutation(len(pairs))[:120]
    results = [planner.plan_pair(*pairs[k]) for k in order]
    return situation, candidates, [pairs[k] for k in order], results


def _feasible(fast_labels):
    situation, candidates, _, results = fast_labels
    feasible = [r for r in results if r.feasible]
    assert feasible, "the sample holds no feasible pair"
    return situation, candidates, feasible


def test_a_clear_carry_passes_and_a_wall_at_link_five_is_found(fast_labels):
    situation, candidates, feasible = _feasible(fast_labels)
    plan = feasible[0]
    arm = ArmCheck(situation, candidates)
    assert arm.check(plan.formation, plan.chain).ok
    # the arm of robot 1 at the middle of the carry, as the check solves it: a thin wall through its link 5
    t, q = arm_samples(plan.chain, arm.spacing, arm.grasp_radius)
    k = len(t) // 2
    from cograsp.runtime.arm.ik import track
    from cograsp.runtime.arm.poses import grasp_tool_rotations  # noqa: F401  (the rule the check uses)

    obj = situation.object
    g = candidates.grasp_index[plan.i]
    c, s = np.cos(q[:, 6]), np.sin(q[:, 6])
    p_grasp = np.stack([c * obj.grasp_points[g, 0] - s * obj.grasp_points[g, 1],
                        s * obj.grasp_points[g, 0] + c * obj.grasp_points[g, 1]], -1) + q[:, 4:6]
    n = np.stack([c * arm.normals[g, 0] - s * arm.normals[g, 1], s * arm.normals[g, 0] + c * arm.normals[g, 1]], -1)
    p_arm, R_arm = arm.targets(q[:, 0:2], p_grasp, n, arm.z_carry)
    start, _ = arm._cold_answers(plan.i, (0.0, 0.0))
    tr = track(p_arm, R_arm, start.q)
    centres, _ = link_spheres(dh_frames_batch(tr.q[k:k + 1]))
    link5 = int(np.flatnonzero(SPHERES.weights[:, 0, 4] > 0)[0])   # a sphere on link 5 (from frame 4)
    p = centres[0, link5, :2] @ arm.R_base.T + arm._arm_base(q[k:k + 1, 0:2])[0, :2]
    wall = Obstacle("probe_wall", "wall", (float(p[0]), float(p[1])), (0.04, 0.04), 0.0, 2.0)
    scene = dataclasses.replace(situation.scene, obstacles=situation.scene.obstacles + (wall,))
    walled = ArmCheck(dataclasses.replace(situation, scene=scene), candidates)
    result = walled.check(plan.formation, plan.chain)
    assert not result.ok
    assert result.violations[0].kind in ("robot1_arm_hits_probe_wall", "robot2_arm_hits_probe_wall")
    assert "probe_wall" in result.violations[0].detail


def test_a_base_pulled_away_from_its_grasp_is_out_of_reach(fast_labels):
    situation, candidates, feasible = _feasible(fast_labels)
    plan = feasible[0]
    C = plan.chain.control_points.copy()
    mid = len(C) // 2
    away = C[mid, :, 0:2] - C[mid, :, 4:6]
    C[mid, :, 0:2] += 0.5 * away / np.linalg.norm(away, axis=1, keepdims=True)   # robot 1's base 0.5 m off
    result = ArmCheck(situation, candidates).check(plan.formation, Chain(C, plan.chain.h))
    assert not result.ok
    assert result.violations[0].kind == "robot1_arm_reach"


def test_the_fast_judge_never_calls_feasible_what_a_denser_recheck_rejects(fast_labels):
    situation, candidates, feasible = _feasible(fast_labels)
    arm = ArmCheck(situation, candidates, spacing=0.01)
    for plan in feasible:
        dense = check_at(situation, plan.formation, plan.chain, 200)
        assert dense.ok, (plan.i, plan.j, dense.first)
        assert arm.check(plan.formation, plan.chain).ok, (plan.i, plan.j)


def test_shared_work_gives_the_labels_of_planning_pair_by_pair(fast_labels):
    """One planner for the situation (grids, fields, arm cold starts shared) against a fresh planner per pair
    that is handed only the object paths verified so far (the labels' order is part of their definition)."""
    situation, candidates, pairs, results = fast_labels
    paths: list[np.ndarray] = []
    for (i, j), shared in list(zip(pairs, results))[:40]:
        alone = CooperativePlanner(situation, candidates, FAST)
        alone.object_paths = list(paths)
        r = alone.plan_pair(i, j)
        assert (r.feasible, r.reason) == (shared.feasible, shared.reason), (i, j)
        paths = alone.object_paths


def test_a_fast_verdict_not_verified_says_it_is_no_proof(fast_labels):
    _, _, _, results = fast_labels
    from cograsp.runtime.planning.planner import PROOF_REASONS, REASONS, UNPROVED_REASONS

    assert "not_proved" in REASONS and "not_proved" in UNPROVED_REASONS and "not_proved" not in PROOF_REASONS
    assert {r.reason for r in results} <= set(REASONS) | {""}
    assert all(r.reason != "no_region_chain" and r.reason != "nlp_infeasible" for r in results)
