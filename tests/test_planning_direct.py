"""The planner's direct routes (rigid, shifted bases, borrowed object paths) and its fine prefilter, on the training
bar situation of the planner benchmark (m = 81): outcomes, and soundness of the fine prefilter."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.planning.planner import MAX_POINTS_PER_SEGMENT, REASONS, CooperativePlanner, PlannerOptions
from cograsp.runtime.planning.prefilter import FormationGrid
from cograsp.runtime.planning.recheck import recheck
from cograsp.runtime.planning.rigid import rigid_chain
from cograsp.runtime.planning.shifted import BaseClearance, shift_bases, shifted_chain
from cograsp.runtime.scene.tasks import load_task

TASK = Path(__file__).resolve().parents[1] / "configs/tasks/bench_bar.yaml"
OPTIONS = PlannerOptions(use_cache=False, near_miss=-1e9)  # direct routes and proofs only: no regions, no NLP


@pytest.fixture(scope="module")
def situation():
    return load_task(TASK).situation


def _corridor(planner, i, j):
    formation, pre = planner.prefilter(i, j, want_path=True)
    assert pre.possible
    return formation, planner.relaxer.relax(formation, pre.warm_path)


def test_shifted_bases_solve_a_pair_the_rigid_formation_cannot(situation):
    planner = CooperativePlanner(situation, options=OPTIONS)
    formation, corridor = _corridor(planner, 20, 69)
    h = OPTIONS.nlp.segment_duration / MAX_POINTS_PER_SEGMENT
    rigid = recheck(situation, formation, rigid_chain(formation, corridor[:, 4:7], h))
    assert not rigid.ok and rigid.first.kind.startswith("base2_hits")
    shifted = shift_bases(situation, formation, corridor[:, 4:7], BaseClearance(situation))
    moved = np.linalg.norm(shifted.offsets, axis=2)
    assert moved[0].max() == 0.0                                  # the start is the candidates' configuration
    assert 0.0 < moved.max() <= formation.formation_radius.max()
    chain = shifted_chain(formation, corridor[:, 4:7], shifted.offsets, h)
    assert recheck(situation, formation, chain).ok
    result = planner.plan_pair(20, 69)
    assert result.feasible and "shifted" in result.detail and result.attempts == 0
    assert recheck(situation, result.formation, result.chain).ok


def test_a_pair_fits_another_pairs_object_path(situation):
    # the mechanism alone: along the borrowed path robot 1's arm passes 8.7 mm from divider_south, which the arm
    # check (1 cm) refuses (tests/test_planning_arm.py covers the arm check)
    options = OPTIONS._replace(arm_check=False)
    planner = CooperativePlanner(situation, options=options)
    alone = planner.plan_pair(21, 70)
    assert not alone.feasible and alone.reason == "bases_blocked" and alone.reason in REASONS
    assert "bases_blocked" in alone.detail or "inside an obstacle" in alone.detail
    donor = planner.plan_pair(20, 69)
    assert donor.feasible and len(planner.object_paths) == 1
    borrowed = planner.plan_pair(21, 70)
    assert borrowed.feasible and "another pair's object path" in borrowed.detail
    assert recheck(situation, borrowed.formation, borrowed.chain).ok
    # without borrowing the verdict stays what it was
    plain = CooperativePlanner(situation, options=options._replace(borrow_paths=False))
    plain.plan_pair(20, 69)
    assert not plain.plan_pair(21, 70).feasible


def test_the_fine_prefilter_is_sound_and_sharper(situation):
    """No pair the planner verifies is rejected by the fine grid; some pairs the coarse grid passes are."""
    planner = CooperativePlanner(situation, options=OPTIONS)
    rng = np.random.default_rng(3)
    pairs = planner.all_pairs()
    sample = [pairs[k] for k in rng.choice(len(pairs), 60, replace=False)]
    feasible, sharper = 0, 0
    for i, j in sample:
        formation, coarse = planner.prefilter(i, j)
        if formation is None or not coarse.possible:
            continue
        fine = planner.fine_grid.check(formation, want_path=False)
        result = planner.plan_pair(i, j)
        if result.feasible:
            feasible += 1
            assert fine.possible, (i, j)
        sharper += not fine.possible
        if not fine.possible:
            assert result.reason == "no_corridor" and result.detail.startswith("fine prefilter")
    assert feasible >= 5 and sharper >= 1, (feasible, sharper)


def test_fine_grid_layers_are_computed_on_demand_and_match_the_full_turn(situation):
    grid = FormationGrid(situation, 0.05, math.radians(5.0), 0.0125)
    few = grid.object_possible_layers(np.array([3, 40]))
    assert grid._object_done.sum() == 2
    full = FormationGrid(situation, 0.05, math.radians(5.0), 0.0125).object_possible
    assert np.array_equal(few, full[[3, 40]])


def test_corridor_stays_inside_the_yaw_window(situation):
    planner = CooperativePlanner(situation, options=OPTIONS)
    for i, j in ((6, 64), (38, 63)):
        formation, corridor = _corridor(planner, i, j)
        lo, hi = formation.yaw_range
        assert not formation.turns_freely
        turn = corridor[:, 6] - formation.q0[6]
        assert lo < turn.min() and turn.max() < hi


def test_strided_lookup_on_a_fresh_field_with_a_small_pad():
    """The first strided lookup on a field that needs only a little padding (once returned a shifted window)."""
    from cograsp.runtime.planning.fields import DistanceField, lookup_on_grid

    rng = np.random.default_rng(0)
    field = DistanceField(rng.uniform(0, 1, (40, 50)), np.array([0.0, 0.0]), 0.01, outside=7.0)
    first = np.array([0.0031, 0.0042])
    offsets = np.array([[-0.02, 0.0], [0.0, -0.03], [0.011, 0.022]])  # 2-3 cells beyond the field's edge
    fast = lookup_on_grid(field, first, 0.02, (20, 25), offsets)
    xs, ys = first[0] + 0.02 * np.arange(25), first[1] + 0.02 * np.arange(20)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1)
    np.testing.assert_array_equal(fast, field.lookup(pts[None] + offsets[:, None, None, :]))
