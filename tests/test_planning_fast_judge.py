"""The fast judge (``PlannerOptions(regions=False)``, what complete labels use) on the training bar situation of the
planner benchmark: its feasible verdicts hold up to an independent, denser check, and the work a planner shares
across the pairs of a situation does not change a label."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cograsp.learning.data.spec import pair_sample
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.arm_check import ArmCheck
from cograsp.runtime.planning.planner import UNPROVED_REASONS, CooperativePlanner, PlannerOptions
from cograsp.runtime.planning.recheck import check_at
from cograsp.runtime.scene.tasks import load_task

TASK = Path(__file__).resolve().parents[1] / "configs/tasks/bench_bar.yaml"
FAST = PlannerOptions(use_cache=False, regions=False)
REFERENCE_SAMPLES = 120   # per segment: denser than the re-check's own spacing rule gives these chains


@pytest.fixture(scope="module")
def labelled():
    """(situation, candidates, planner, pairs, results): 60 pairs in the seeded plan order, one fast planner."""
    situation = load_task(TASK).situation
    candidates = sample_grasp_candidates(situation)
    planner = CooperativePlanner(situation, candidates, options=FAST)
    pairs = [tuple(int(v) for v in p) for p in pair_sample(candidates.m, 60, 0, situation.content_hash())]
    results = []
    for i, j in pairs:
        before = list(planner.object_paths)
        results.append((planner.plan_pair(i, j), before))
    return situation, candidates, planner, pairs, results


def test_the_fast_judge_never_calls_feasible_what_a_denser_check_rejects(labelled):
    situation, candidates, _, _, results = labelled
    feasible = [r for r, _ in results if r.feasible]
    assert len(feasible) >= 3, "the sample should hold feasible pairs"
    assert {r.reason for r, _ in results if not r.feasible} & (set(UNPROVED_REASONS) | {"bases_blocked"})
    arms = ArmCheck(situation, candidates)   # a fresh one: no cold starts shared with the planner's
    for r in feasible:
        dense = check_at(situation, r.formation, r.chain, REFERENCE_SAMPLES)
        assert dense.ok, (r.i, r.j, dense.first)
        assert arms.check(r.formation, r.chain).ok, (r.i, r.j)
        assert r.attempts == 0   # no NLP: a direct route


def test_work_shared_across_pairs_gives_the_labels_of_pair_by_pair_planning(labelled):
    situation, candidates, _, pairs, results = labelled
    # pair by pair: a fresh planner for each pair (no shared fields, layers, corridors or cold starts), given only
    # the object paths the shared planner had verified before that pair (what the direct routes borrow)
    rng = np.random.default_rng(3)
    picked = sorted(rng.choice(len(pairs), 10, replace=False).tolist())
    picked += [k for k, (r, _) in enumerate(results) if r.feasible][:2]
    for k in sorted(set(picked)):
        shared, paths_before = results[k]
        alone = CooperativePlanner(situation, candidates, options=FAST)
        alone.object_paths.extend(paths_before)
        mine = alone.plan_pair(*pairs[k])
        assert (mine.feasible, mine.reason) == (shared.feasible, shared.reason), pairs[k]
