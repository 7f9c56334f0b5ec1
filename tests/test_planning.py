"""Planner pieces (paper App. B): Bezier algebra, constraint Jacobians, formation geometry, prefilter, re-check,
region cache, and plan_pair on a pair that must be feasible."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import Polygon, box

from cograsp.runtime.geometry.convex import batch_penetration
from cograsp.runtime.planning import regions as regions_module
from cograsp.runtime.planning.bezier import Chain, basis, quadratic_energy
from cograsp.runtime.planning.formation import (
    BEARING_ALLOWANCE,
    arm_posture_ranges,
    check_start,
    choose_yaw_range,
    footprint_clearance,
    pair_formation,
)
from cograsp.runtime.planning.nlp import PairConstraints
from cograsp.runtime.planning.planner import REASONS, CooperativePlanner, PlannerError, PlannerOptions
from cograsp.runtime.planning.prefilter import configurations_along
from cograsp.runtime.planning.recheck import MIN_SAMPLES_PER_SEGMENT, cspace_depth, recheck, screen_samples
from cograsp.runtime.planning.rigid import rigid_chain
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.scene.world import scene_geometry

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _rows(candidates, grasp: int, sample: int) -> int:
    idx = np.flatnonzero((candidates.grasp_index == grasp) & (candidates.sample_index == sample))
    assert len(idx) == 1, f"candidate grasp {grasp} sample {sample} missing"
    return int(idx[0])


@pytest.fixture(scope="module")
def straight():
    """The lab bar along x on table_1, and the pair holding both ends from outside (bases at angle 0 and pi):
    it can be carried end-first through the 0.65 m passage."""
    situation = load_task(CONFIGS / "tasks/lab_bar_straight.yaml").situation
    # generous budgets: a slower CI machine must not turn this verdict into a time-out
    planner = CooperativePlanner(situation, options=PlannerOptions(regions_time_limit=120.0, pair_time_limit=60.0))
    c = planner.candidates
    return situation, planner, _rows(c, 3, 0), _rows(c, 7, 30)


@pytest.fixture(scope="module")
def feasible_result(straight):
    situation, planner, i, j = straight
    return planner.plan_pair(i, j)


# -- Bezier algebra ----------------------------------------------------------------------------------------------


def test_bezier_derivatives_match_finite_differences():
    rng = np.random.default_rng(0)
    C = rng.normal(size=(1, 4, 3))
    h = 0.7
    s = np.linspace(0.05, 0.95, 7)
    eps = 1e-6
    B, dB, ddB = basis(s, h)
    Bp, Bm = basis(s + eps, h)[0], basis(s - eps, h)[0]
    np.testing.assert_allclose((Bp - Bm) / (2 * eps * h), dB, atol=1e-6)
    dBp, dBm = basis(s + eps, h)[1], basis(s - eps, h)[1]
    np.testing.assert_allclose((dBp - dBm) / (2 * eps * h), ddB, atol=1e-4)
    chain = Chain(C, h)
    np.testing.assert_allclose(chain.at(s * h), B @ C[0], atol=1e-12)


@pytest.mark.parametrize("derivative", [1, 2])
def test_quadratic_energy_matches_dense_integral(derivative):
    rng = np.random.default_rng(1)
    c = rng.normal(size=4)
    h = 1.3
    Q = quadratic_energy(h, derivative)
    s = np.linspace(0, 1, 20001)
    values = basis(s, h)[derivative] @ c
    assert c @ Q @ c == pytest.approx(np.trapezoid(values**2, s * h), rel=1e-6)


def test_constraint_jacobian_matches_finite_differences(straight):
    situation, planner, i, j = straight
    cons = PairConstraints(planner.formation(i, j))
    rng = np.random.default_rng(2)
    q = planner.formation(i, j).q0[None, :] + rng.normal(scale=0.2, size=(5, 7))
    _, jac = cons.evaluate(q)
    eps = 1e-7
    for d in range(7):
        dq = np.zeros(7)
        dq[d] = eps
        fd = (cons.evaluate(q + dq)[0] - cons.evaluate(q - dq)[0]) / (2 * eps)
        np.testing.assert_allclose(fd, jac[:, :, d], atol=1e-5, rtol=1e-5)


# -- formation -----------------------------------------------------------------------------------------------------


def test_footprint_clearance_matches_shapely(straight):
    situation, planner, i, j = straight
    c = planner.candidates
    T0 = situation.T_world_object_start
    base = situation.robots.base
    yaws = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    for row in (i, j, 5, 40):
        p_object_base = T0.inverse_apply(c.configs[row, :2])
        ours = footprint_clearance(situation, p_object_base, yaws)
        obj = Polygon(situation.object.polygon)
        size = np.array(base.footprint) + 2 * base.margin
        for k, dyaw in enumerate(yaws):
            fp = affinity.rotate(box(-size[0] / 2, -size[1] / 2, size[0] / 2, size[1] / 2),
                                 base.yaw - (T0.yaw + dyaw), origin=(0, 0), use_radians=True)
            fp = affinity.translate(fp, *p_object_base)
            assert ours[k] == pytest.approx(fp.distance(obj), abs=1e-9)


def test_start_checks_name_the_reason(straight):
    situation, planner, i, j = straight
    c = planner.candidates
    same = np.flatnonzero(c.grasp_index == c.grasp_index[i])
    other = int(same[same != i][0])
    assert check_start(situation, c, i, other).reason == "same_grasp_point"
    # two bases next to each other on neighbouring grasp points overlap
    d = np.abs(c.configs[:, None, :2] - c.configs[None, :, :2])
    box_size = np.array(situation.robots.base.footprint) + 2 * situation.robots.base.margin
    overlap = (d[..., 0] < box_size[0]) & (d[..., 1] < box_size[1]) & (c.grasp_index[:, None] != c.grasp_index)
    a, b = map(int, np.argwhere(overlap)[0])
    result = planner.plan_pair(a, b)
    assert (result.feasible, result.reason) == (False, "bases_overlap")
    assert result.reason in REASONS


def test_bad_pair_indices_raise_clear_errors(straight):
    situation, planner, i, j = straight
    m = planner.candidates.m
    with pytest.raises(PlannerError, match=re.escape(f"pair index j={m} is out of range (valid: 0..{m - 1}")):
        planner.plan_pair(i, m)
    with pytest.raises(PlannerError, match="names one candidate twice"):
        planner.plan_pair(i, i)


# -- the whole pipeline on a pair that must be feasible --------------------------------------------------------------


def test_end_first_pair_is_feasible_and_rechecked(feasible_result):
    result = feasible_result
    assert result.feasible, (result.reason, result.detail)
    assert result.recheck is not None and result.recheck.ok
    # every segment sampled densely: 50 a segment, or (a chain of short segments) points at most 5 mm apart
    assert result.recheck.samples >= MIN_SAMPLES_PER_SEGMENT * result.chain.segments
    assert set(result.timings) >= {"prefilter", "corridor", "total"}
    q = result.chain.sample(50)[1]
    np.testing.assert_allclose(q[0], result.formation.q0, atol=1e-6)
    assert np.linalg.norm(q[-1, 4:6] - np.array([6.5, 1.2])) < 1e-3


def test_the_nlp_also_solves_the_end_first_pair(straight):
    """With the rigid corridor switched off, regions and the App. B NLP find a re-checked trajectory."""
    situation, planner, i, j = straight
    nlp_only = CooperativePlanner(situation, planner.candidates, planner.options._replace(direct=False))
    result = nlp_only.plan_pair(i, j)
    assert result.feasible, (result.reason, result.detail)
    assert result.attempts >= 1 and result.recheck.ok
    assert set(result.timings) >= {"prefilter", "corridor", "regions", "nlp", "recheck", "total"}


def test_rigid_chain_keeps_the_formation_and_is_c1(straight):
    """Bases attached to an object path that turns: C1 at every junction, at rest at both ends, exactly at their
    formation places at the junctions, and within a fraction of a millimetre of them in between."""
    situation, planner, i, j = straight
    f = planner.formation(i, j)
    n = 40
    yaw = f.q0[6] + np.linspace(0.0, 1.2, n) ** 2
    xy = f.q0[4:6] + np.column_stack([np.linspace(0, 2.0, n), 0.3 * np.sin(np.linspace(0, 3, n))])
    chain = rigid_chain(f, np.column_stack([xy, yaw]))
    C = chain.control_points
    np.testing.assert_allclose(C[1:, 0], C[:-1, 3], atol=1e-12)
    np.testing.assert_allclose(C[1:, 1] - C[1:, 0], C[:-1, 3] - C[:-1, 2], atol=1e-12)
    np.testing.assert_allclose(C[0, 1], C[0, 0], atol=1e-12)
    np.testing.assert_allclose(C[-1, 2], C[-1, 3], atol=1e-12)
    np.testing.assert_allclose(C[0, 0], f.q0, atol=1e-9)
    _, q, _, _ = chain.sample(50)
    places = configurations_along(f, q[:, 4:6], q[:, 6])
    ends = np.r_[np.arange(0, len(q), 50), np.arange(49, len(q), 50)]   # segment end samples
    np.testing.assert_allclose(places[ends], q[ends], atol=1e-9)
    assert np.abs(places - q).max() < 5e-4
    with pytest.raises(ValueError, match="at least 2 object poses"):
        rigid_chain(f, np.zeros((1, 3)))


def test_prefilter_passes_a_feasible_pair(straight):
    situation, planner, i, j = straight
    _, pre = planner.prefilter(i, j)
    assert pre.possible


def test_recheck_rejects_a_corrupted_trajectory(straight, feasible_result):
    """The checker can fail: the verified trajectory with the object pushed 0.3 m into wall_1 mid-way, and with
    robot 1 pushed into table_1 at the start of the second segment."""
    situation, planner, i, j = straight
    chain, formation = feasible_result.chain, feasible_result.formation
    q = chain.sample(50)[1]
    # the sample where the object is closest to the passage: move it 0.3 m south, into wall_1
    k = int(np.argmin(np.abs(q[:, 4] - 4.15) + np.abs(q[:, 5] - 2.3)))
    seg = min(k // 50, chain.segments - 1)
    bad = chain.control_points.copy()
    bad[seg, 1:3, 5] -= 0.3
    check = recheck(situation, formation, Chain(bad, chain.h))
    assert not check.ok
    kinds = {v.kind for v in check.violations}
    assert "object_hits_wall_1" in kinds
    assert check.first.time == pytest.approx(seg * chain.h, abs=chain.h)

    bad = chain.control_points.copy()
    table = situation.scene.obstacle("table_1")
    bad[1, 1:3, 0:2] = table.center
    check = recheck(situation, formation, Chain(bad, chain.h))
    assert "base1_hits_table_1" in {v.kind for v in check.violations}


def test_the_base_obstacle_depth_matches_the_footprint_penetration(straight):
    """The re-check's base-obstacle depth (centre depth in the C-space obstacle) against the polygon SAT
    penetration of the grown footprint, and against shapely for which footprints overlap at all."""
    situation, *_ = straight
    base = situation.robots.base
    corners = base.clearance_polygon().vertices
    rng = np.random.default_rng(3)
    centres = rng.uniform(situation.scene.lower, situation.scene.upper, (4000, 2))
    footprints = centres[:, None, :] + corners[None]
    geometry = scene_geometry(situation.scene)
    hits = 0
    for o, cspace in zip(situation.scene.obstacles, geometry.base_cspace_obstacles):
        fast = cspace_depth(cspace, centres)
        hits += int((fast > 0).sum())
        slow = batch_penetration(footprints, o.polygon.vertices)
        assert np.allclose(fast, slow, atol=1e-9), o.name
        wall = Polygon(o.polygon.vertices)
        overlaps = np.array([wall.intersection(Polygon(fp)).area > 1e-9 for fp in footprints[:400]])
        assert np.array_equal(fast[:400] > 1e-6, overlaps), o.name
    assert hits > 100  # the samples do test overlaps, not only free space


def test_the_screened_recheck_gives_the_dense_verdict(straight, feasible_result):
    """The screen's samples are dense samples, so screening changes no verdict: a verified chain passes both ways,
    and corrupted copies fail both ways."""
    situation, planner, i, j = straight
    chain, formation = feasible_result.chain, feasible_result.formation
    assert screen_samples(50) == 8 and screen_samples(51) == 6 and screen_samples(53) == 5
    dense_s, screen_s = np.linspace(0, 1, 50), np.linspace(0, 1, screen_samples(50))
    assert all(np.isclose(dense_s, s).any() for s in screen_s)
    assert recheck(situation, formation, chain, screen=True).ok and recheck(situation, formation, chain).ok
    rng = np.random.default_rng(0)
    for _ in range(6):
        bad = chain.control_points.copy()
        seg = rng.integers(1, chain.segments - 1)
        bad[seg, 1:3, rng.integers(0, 6)] += rng.choice([-1, 1]) * rng.uniform(0.05, 0.4)
        dense = recheck(situation, formation, Chain(bad, chain.h))
        screened = recheck(situation, formation, Chain(bad, chain.h), screen=True)
        assert screened.ok == dense.ok
        if not dense.ok:
            assert {v.kind for v in screened.violations} <= {v.kind for v in dense.violations}


def _collisions_by_brute_force(situation, chain, per_segment=50):
    """{kind: (time of the first violation, its amount)} for the re-check's collision kinds, every sample tested
    with polygon SAT (no broad phase, no C-space obstacles): the slow reference of the re-check."""
    t, q, _, _ = chain.sample(per_segment)
    corners = situation.robots.base.clearance_polygon().vertices
    out = {}

    def first(kind, amount):
        bad = np.flatnonzero(amount > 1e-3)
        if len(bad):
            out[kind] = (float(t[bad[0]]), float(amount[bad[0]]))

    for i in range(2):
        footprints = q[:, None, 2 * i:2 * i + 2] + corners[None]
        for o in situation.scene.obstacles:
            first(f"base{i + 1}_hits_{o.name}", batch_penetration(footprints, o.polygon.vertices))
        for piece in situation.object.convex_pieces:
            c, s = np.cos(q[:, 6]), np.sin(q[:, 6])
            world_piece = np.stack([c[:, None] * piece.vertices[None, :, 0] - s[:, None] * piece.vertices[None, :, 1],
                                    s[:, None] * piece.vertices[None, :, 0] + c[:, None] * piece.vertices[None, :, 1]],
                                   axis=-1) + q[:, None, 4:6]
            depth = np.array([batch_penetration(footprints[k:k + 1], world_piece[k])[0] for k in range(len(t))])
            first(f"base{i + 1}_hits_object", depth)
    for name, depth in scene_geometry(situation.scene).object_overlaps(situation.object, q[:, 4:7]).items():
        first("object_outside_map" if name == "bounds" else f"object_hits_{name}", depth)
    return out


def test_the_recheck_broad_phase_misses_no_collision(straight, feasible_result):
    """The re-check's collision findings (first time and amount per kind) equal a brute-force SAT reference on the
    verified chain and on corrupted copies that hit walls, tables and the object."""
    situation, planner, i, j = straight
    chain, formation = feasible_result.chain, feasible_result.formation
    rng = np.random.default_rng(5)
    q = chain.sample(50)[1]
    mid = min(int(np.argmin(np.abs(q[:, 4] - 4.15) + np.abs(q[:, 5] - 2.3))) // 50, chain.segments - 2)
    kinds_seen = set()
    for trial in range(9):
        bad = chain.control_points.copy()
        if trial == 1:
            bad[mid, 1:3, 5] -= 0.3                                          # the object into wall_1
        elif trial == 2:
            bad[1, 1:3, 0:2] = situation.scene.obstacle("table_1").center    # robot 1 onto the table
        elif trial == 3:
            bad[mid, 1:3, 2:4] = bad[mid, 1:3, 4:6]                          # robot 2 onto the object
        elif trial:
            for seg in rng.choice(np.arange(1, chain.segments - 1), 3, replace=False):
                bad[seg, 1:3, rng.integers(0, 7)] += rng.choice([-1, 1]) * rng.uniform(0.1, 0.6)
        corrupted = Chain(bad, chain.h)
        reference = _collisions_by_brute_force(situation, corrupted)
        found = {v.kind: (v.time, v.amount) for v in recheck(situation, formation, corrupted).violations
                 if "hits" in v.kind or v.kind == "object_outside_map"}
        assert found.keys() == reference.keys(), trial
        for kind, (time, amount) in reference.items():
            assert found[kind][0] == pytest.approx(time, abs=1e-9) and found[kind][1] == pytest.approx(amount, abs=1e-6)
        kinds_seen |= set(found)
    assert {"object_hits_wall_1", "base1_hits_table_1", "base2_hits_object"} <= kinds_seen


def test_base_regions_load_from_cache(straight, monkeypatch):
    situation, planner, i, j = straight
    first = regions_module.base_regions(situation.scene)
    path = regions_module.cache_dir() / f"{regions_module.base_region_key(situation.scene)}.npz"
    assert path.is_file()

    def no_recompute(self):
        raise AssertionError("cached regions were recomputed")

    monkeypatch.setattr(regions_module.BaseRegionBuilder, "cover", no_recompute)
    again = regions_module.base_regions(situation.scene)
    assert len(again) == len(first)
    for a, b in zip(first.A, again.A):
        np.testing.assert_array_equal(a, b)


def test_base_regions_are_collision_free(straight):
    """Every cached base region, sampled densely, holds only free base places (exact footprint check)."""
    situation, planner, i, j = straight
    regions = regions_module.base_regions(situation.scene)
    rng = np.random.default_rng(3)
    lo, hi = situation.scene.lower, situation.scene.upper
    pts = rng.uniform(lo, hi, size=(20000, 2))
    inside = regions.contains(pts).any(axis=0)
    assert inside.mean() > 0.3
    assert situation.geometry.base_free(pts[inside]).all()


def test_formation_of_the_feasible_pair(straight):
    situation, planner, i, j = straight
    f = pair_formation(situation, planner.candidates, i, j)
    np.testing.assert_allclose(f.p_object_grasp, [[0.315, 0.0], [-0.315, 0.0]])
    np.testing.assert_allclose(f.p_object_base, [[0.865, 0.0], [-0.865, 0.0]], atol=1e-12)
    # bar ends: the footprint (0.746 x 0.577 with margin) is 0.55 - 0.373 = 0.177 m from the bar end at yaw 0;
    # over a full turn its corner (0.4715 m from its centre) comes closest: 0.55 - 0.4715 = 0.0785 m
    np.testing.assert_allclose(f.formation_radius, 0.0785, atol=2e-3)
    # the clearance allows a full turn; joint 1 does not. Robot 1 (grasp at bearing pi) reaches back over its
    # shoulder (q1 = 0), robot 2 (bearing 0) faces its grasp: both follow 154.1 - 20 = 134.1 deg either way, and
    # the pair keeps 5 deg more off each end for the bases' drift
    assert f.max_yaw_change == pytest.approx(math.pi)
    np.testing.assert_allclose(f.bearing_range, math.radians(134.1) * np.array([[-1, 1], [-1, 1]]), atol=1e-3)
    np.testing.assert_allclose(f.yaw_range, np.array([-1, 1]) * (math.radians(134.1) - BEARING_ALLOWANCE), atol=1e-3)


LIMIT, MARGIN = math.radians(154.1), math.radians(20.0)


@pytest.mark.parametrize("bearing_deg, ranges_deg", [
    (0.0, [(-134.1, 134.1)]),                        # facing only: reaching back would start at -180
    (180.0, [(-134.1, 134.1)]),                      # reaching back only (q1 = 0)
    (90.0, [(-224.1, 44.1), (-44.1, 224.1)]),        # q1 = 90 or -90
    (-150.0, [(-134.1 - 30.0, 134.1 - 30.0)]),       # q1 = 30 (facing, q1 = -150, is past 134.1)
    (120.0, [(-254.1, 14.1), (-74.1, 194.1)])])
def test_arm_posture_ranges_by_hand(bearing_deg, ranges_deg):
    """By hand: joint 1 at q1 follows a turn in [-134.1 - q1, 134.1 - q1] deg; q1 is the bearing (facing) or the
    bearing -+ 180 (reaching back), and a posture counts only if q1 itself is within 134.1 deg."""
    got = arm_posture_ranges(math.radians(bearing_deg), LIMIT, MARGIN)
    np.testing.assert_allclose(np.degrees(got), ranges_deg, atol=0.05)
    assert arm_posture_ranges(1.0, math.pi, 0.0) == [(-math.pi, math.pi)]


def test_yaw_range_picks_postures_that_turn_together():
    """Grasps at bearings 90 and -90 deg (robots at both ends of a bar lying along y): facing, each arm follows
    only 44.1 deg one way; with one arm reaching back both follow 224.1 deg the same way (clipped to 180)."""
    postures = [arm_posture_ranges(math.radians(b), LIMIT, MARGIN) for b in (90.0, -90.0)]
    (lo, hi), bearing = choose_yaw_range(math.pi, postures)
    assert hi - lo == pytest.approx(math.pi + math.radians(44.1) - BEARING_ALLOWANCE, abs=1e-6)
    assert lo == pytest.approx(-math.pi)
    np.testing.assert_allclose(np.degrees(bearing), [[-224.1, 44.1], [-224.1, 44.1]], atol=0.05)
    # a fixed goal that needs +90 deg picks the other way round
    (lo, hi), _ = choose_yaw_range(math.pi, postures, goal_turn=math.radians(90.0))
    assert lo == pytest.approx(-math.radians(44.1) + BEARING_ALLOWANCE) and hi == pytest.approx(math.pi)
    # the clearance window still bounds it
    (lo, hi), _ = choose_yaw_range(0.5, postures)
    assert (lo, hi) == pytest.approx((-0.5, 0.5))


def test_recheck_rejects_a_carry_that_turns_past_joint_1(straight):
    """The verified straight carry passes; the same chain turning the object (and both bases with it, rigidly)
    by 3 rad about its centre keeps every geometric constraint the annulus and formation state, but each grasp's
    bearing turns 3 rad: joint 1 cannot follow and the re-check says so."""
    situation, planner, i, j = straight
    f = pair_formation(situation, planner.candidates, i, j)
    f = f._replace(yaw_range=(-math.pi, math.pi))  # leave only the bearing check to catch it
    turns = np.linspace(0.0, 3.0, 5)
    c0 = f.q0[4:6]
    rows = []
    for a in turns:
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        rows.append(np.r_[c0 + R @ (f.q0[0:2] - c0), c0 + R @ (f.q0[2:4] - c0), c0, f.q0[6] + a])
    rows = np.array(rows)
    # a C1 chain through the poses: control points on the chords (zero end velocities)
    C = np.stack([np.stack([rows[k], (2 * rows[k] + rows[k + 1]) / 3, (rows[k] + 2 * rows[k + 1]) / 3,
                            rows[k + 1]]) for k in range(len(rows) - 1)])
    check = recheck(situation, f, Chain(C, 1.0), 50)
    kinds = {v.kind for v in check.violations}
    assert {"robot1_bearing", "robot2_bearing"} <= kinds


def test_a_pair_that_must_turn_the_object_is_feasible():
    """The bar lies across the passage direction; held at both ends it can only pass end-first, so the planner
    must turn it by about 90 degrees before the passage, and the re-checked trajectory does."""
    situation = load_task(CONFIGS / "tasks/lab_bar_across.yaml").situation
    planner = CooperativePlanner(situation, options=PlannerOptions(regions_time_limit=120.0, pair_time_limit=60.0))
    c = planner.candidates
    i, j = _rows(c, 3, 15), _rows(c, 7, 45)  # bases along the bar's axis, beyond both ends
    result = planner.plan_pair(i, j)
    assert result.feasible, (result.reason, result.detail)
    assert result.recheck.ok
    q = result.chain.sample(50)[1]
    in_passage = np.abs(q[:, 4] - 4.15) < 0.25
    assert in_passage.any()
    # end-first: the bar's axis is along x (yaw near 0 or pi) wherever the object is in the passage
    assert np.all(np.abs(np.sin(q[in_passage, 6])) < 0.35)
    assert abs(np.sin(q[0, 6])) > 0.99


def test_grid_lookup_equals_pointwise_lookup(straight):
    """The strided lookup of the prefilter gives exactly the field's nearest-cell lookup, inside and outside."""
    from cograsp.runtime.planning.fields import lookup_on_grid

    situation, planner, _, _ = straight
    grid = planner.grid
    field = grid.base_field
    offsets = np.array([[0.0, 0.0], [0.37, -0.81], [-1.234, 0.05], [5.0, 3.0], [-0.0124, 0.0126]])
    # grid points off the field's cell boundaries (on a boundary round-off may pick either cell, both within the
    # field's error bound), so the nearest-cell lookups must agree exactly
    first = grid.centers[0, 0] + 0.0031
    fast = lookup_on_grid(field, first, 0.1, grid.centers.shape[:2], offsets)
    slow = field.lookup(grid.centers[None] + 0.0031 + offsets[:, None, None, :])
    np.testing.assert_array_equal(fast, slow)
    assert (fast == field.outside).any() and (fast < field.outside).any()   # inside and outside the field
    odd = lookup_on_grid(field, grid.centers[0, 0], 0.07, (5, 7), offsets)  # not a whole number of cells
    xs, ys = grid.centers[0, 0, 0] + 0.07 * np.arange(7), grid.centers[0, 0, 1] + 0.07 * np.arange(5)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1)
    np.testing.assert_array_equal(odd, field.lookup(pts[None] + offsets[:, None, None, :]))


def test_prefilter_components_match_scipy_label():
    """The prefilter's connected components (26-neighbourhood) are scipy.ndimage.label's, cell for cell up to the
    label numbers, on random masks of the grids' shapes (a layer of one, of two, many)."""
    from scipy.ndimage import label

    from cograsp.runtime.planning import prefilter

    rng = np.random.default_rng(3)
    for shape in ((1, 60, 100), (2, 60, 100), (36, 60, 100), (7, 120, 200)):
        for density in (0.2, 0.35, 0.6):
            mask = rng.random(shape) < density
            ours = prefilter._components(mask)
            ref, _ = label(mask, structure=np.ones((3, 3, 3), dtype=bool))
            assert np.array_equal(ours > 0, mask)
            # the same partition: label pairs (ours, ref) map one to one
            pairs = np.unique(np.stack([ours[mask].astype(np.int64), ref[mask]]), axis=1)
            assert len(np.unique(pairs[0])) == pairs.shape[1] == len(np.unique(pairs[1]))


# -- infeasible pairs get the right reason -------------------------------------------------------------------------


def _object_frame_bases(situation, candidates) -> np.ndarray:
    """(m, 2) [m] every candidate's base centre in the object frame at the start."""
    return situation.T_world_object_start.inverse_apply(candidates.configs[:, 0:2])


@pytest.fixture(scope="module")
def far_side(tmp_path_factory):
    """A 1.6 m bar on the lab's table_1, across the passage direction, and every pair whose bases both stand
    behind its long side that faces away from the passage (between its ends)."""
    import yaml

    root = tmp_path_factory.mktemp("far_side")
    (root / "objects").mkdir()
    (root / "tasks").mkdir()
    (root / "objects/long_bar.yaml").write_text(yaml.safe_dump({
        "name": "long_bar", "polygon": [[-0.8, -0.03], [0.8, -0.03], [0.8, 0.03], [-0.8, 0.03]],
        "grasp_points": [[-0.5, -0.03], [0.0, -0.03], [0.5, -0.03], [0.8, 0.0], [0.5, 0.03], [0.0, 0.03],
                         [-0.5, 0.03], [-0.8, 0.0]],
        "grasp_height": 0.45, "thickness": 0.03}))
    task = root / "tasks/far_side.yaml"
    task.write_text("scene: lab\nobject: long_bar\nstart: {table: table_1, yaw: 1.5708}\ngoal: {room: room_a}\n")
    situation = load_task(task).situation
    planner = CooperativePlanner(situation)
    c = planner.candidates
    # object frame +y points away from the passage (the bar's yaw is pi/2; the passage lies at +x)
    assert situation.T_world_object_start.apply(np.array([[0.0, 1.0]]))[0, 0] < situation.T_world_object_start.x
    p = _object_frame_bases(situation, c)
    behind = np.flatnonzero((p[:, 1] > 0.3) & (np.abs(p[:, 0]) < 0.65))
    pairs = [(a, b) for a in behind for b in behind if a < b and check_start(situation, c, a, b).ok]
    return planner, pairs


def test_both_robots_on_the_far_side_are_rejected_by_the_prefilter(far_side):
    """Side by side the formation is 1.6 m wide, turned end-first it spans 0.35 m of reach plus a base beside the
    bar: wider than the 0.65 m passage either way. The prefilter proves most such pairs infeasible at once
    (``no_corridor``); the slow test below plans the rest."""
    planner, pairs = far_side
    assert len(pairs) >= 20
    proven = [planner.plan_pair(a, b) for a, b in pairs if planner.prefilter(a, b)[1].reason == "no_corridor"]
    assert all(r.reason == "no_corridor" for r in proven)
    assert len(proven) >= 2 * len(pairs) // 3
    assert all(r.chain is None and not {"corridor", "regions", "nlp"} & set(r.timings) for r in proven)
    assert all("cannot get closer than" in r.detail for r in proven)


@pytest.mark.slow
def test_no_far_side_pair_is_feasible(far_side):
    planner, pairs = far_side
    verdicts = {pair: planner.plan_pair(*pair) for pair in pairs}
    assert not any(r.feasible for r in verdicts.values())
    assert {r.reason for r in verdicts.values()} <= {"no_corridor", "no_region_chain", "nlp_infeasible",
                                                      "time_limit"}


def test_a_grasp_that_forces_a_base_through_a_wall():
    """Bar along the passage, robot 1 beyond its leading end, robot 2 at the middle of a long side: carried
    end-first, robot 2's base sits 0.57 m off the passage axis. The prefilter proves the pair infeasible, and the
    object path that serves the end-held pair, tried with this pair's bases attached, drives robot 2 into a wall."""
    situation = load_task(CONFIGS / "tasks/lab_bar_straight.yaml").situation
    planner = CooperativePlanner(situation, options=PlannerOptions(regions_time_limit=120.0, pair_time_limit=60.0))
    c = planner.candidates
    i, j = _rows(c, 2, 56), _rows(c, 4, 17)
    p = _object_frame_bases(situation, c)
    assert p[i, 0] > 0.6 and abs(p[i, 1]) < 0.3 and abs(p[j, 0]) < 0.12 and p[j, 1] > 0.5
    result = planner.plan_pair(i, j)
    assert not result.feasible and result.reason == "no_corridor", (result.reason, result.detail)
    assert re.search(r"stuck near x=(3\.\d|4\.[0-4])", result.detail), result.detail   # at the passage (x = 4.15)

    served = planner.plan_pair(_rows(c, 3, 0), _rows(c, 7, 30))   # held at both ends: end-first works
    assert served.feasible
    object_path = served.chain.sample(8)[1][:, 4:7]
    along = rigid_chain(planner.formation(i, j), object_path)
    check = recheck(situation, planner.formation(i, j), along)
    hits = {v.kind for v in check.violations}
    assert hits & {"base2_hits_wall_1", "base2_hits_wall_2"}, hits


def test_a_passage_narrower_than_any_formation_rejects_every_pair(tmp_path):
    """The lab with the passage narrowed to 0.30 m (a base alone is 0.577 m wide with its margin): every pair
    is infeasible, each with a typed reason, and the prefilter decides it at once."""
    import yaml

    scene = yaml.safe_load((CONFIGS / "scenes/lab.yaml").read_text())
    scene["name"] = "lab_narrow"
    scene["obstacles"][0].update(center=[4.15, 1.175], size=[0.5, 2.35])   # wall_1 now ends at y = 2.35
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes/lab_narrow.yaml").write_text(yaml.safe_dump(scene))
    (tmp_path / "tasks").mkdir()
    task = tmp_path / "tasks/narrow.yaml"
    task.write_text("scene: lab_narrow\nobject: lab_bar\nstart: {table: table_1, yaw: 0.0}\ngoal: {room: room_a}\n")
    situation = load_task(task).situation
    planner = CooperativePlanner(situation)
    pairs = planner.all_pairs()[::7]
    results = [planner.plan_pair(i, j) for i, j in pairs]
    assert not any(r.feasible for r in results)
    assert {r.reason for r in results} <= {"same_grasp_point", "bases_overlap", "bases_too_close", "no_corridor"}
    assert sum(r.reason == "no_corridor" for r in results) >= len(results) // 3
    assert all(r.reason in REASONS for r in results)
    # decided before any region growth or NLP (no timing claims: CI machines differ)
    assert not any({"regions", "nlp"} & set(r.timings) for r in results)


def test_every_nlp_attempt_is_bounded_by_the_pair_time_limit(straight):
    """A pair time limit that is already spent gives a typed ``time_limit`` verdict, never a hang."""
    situation, planner, i, j = straight
    capped = CooperativePlanner(situation, planner.candidates,
                                planner.options._replace(direct=False, pair_time_limit=0.0))
    result = capped.plan_pair(i, j)
    assert not result.feasible and result.reason == "time_limit" and result.attempts == 0
    assert result.timings.get("nlp", 0.0) == 0.0   # no solve started


def test_no_base_region_holds_a_blocked_point(straight):
    """``blocked_depth`` is what lets a pair stop at a base point inside an obstacle: no base region (the cover, and
    regions grown with containment points) holds a point deeper than ``BLOCKED_DEPTH``, and such points are exactly
    the non-free ones away from the boundary."""
    situation, planner, i, j = straight
    builder = planner.region_chain.base_builder
    regions = regions_module.base_regions(situation.scene)
    grown = [builder.grow(p, np.stack([p, p + [0.1, 0.0]])) for p in [np.array([2.0, 1.0]), np.array([4.0, 1.5])]]
    rng = np.random.default_rng(5)
    pts = rng.uniform(situation.scene.lower - 0.2, situation.scene.upper + 0.2, size=(40000, 2))
    depth = builder.blocked_depth(pts)
    held = regions.contains(pts).any(axis=0)
    for A, b in [g for g in grown if g is not None]:
        held |= np.all(pts @ A.T <= b + 1e-9, axis=1)
    blocked = depth > regions_module.BLOCKED_DEPTH
    assert blocked.mean() > 0.1 and held.mean() > 0.3
    assert not (held & blocked).any()
    free = builder.is_free(pts)
    assert not (free & blocked).any()
    assert (free | blocked)[np.abs(depth) > 1e-4].all()
    # the depth is the penetration [m]: at the centre of a grown wall, at least its depth in that wall
    wall = builder.obstacle_polygons[0]
    centre = wall.vertices.mean(axis=0)[None]
    inside = -wall.signed_distance_bound(centre)[0]
    assert inside > 0.05 and builder.blocked_depth(centre)[0] >= inside - 1e-12


def test_object_margin_matches_its_probes(straight):
    """``has_margin`` is true exactly when the pose and its 14 probes at the radius are free, and the corridor's
    object poses are moved to poses that keep the margin."""
    situation, planner, i, j = straight
    builder = planner.region_chain.object_builder
    rng = np.random.default_rng(2)
    q = rng.uniform(builder.lower, builder.upper, size=(400, 3))
    r = regions_module.SEED_MARGIN
    got = builder.has_margin(q)
    directions = regions_module._MARGIN_DIRECTIONS
    assert len(directions) == 14 and np.allclose(np.linalg.norm(directions, axis=1), 1.0)
    expected = np.array([builder.is_free(p[None])[0] and builder.is_free(p + r * directions).all() for p in q])
    np.testing.assert_array_equal(got, expected)
    assert 0.05 < got.mean() < 0.95
    assert builder.has_margin(np.zeros((0, 3))).shape == (0,)
    assert planner.region_chain.free_object_poses(np.zeros((0, 3))).shape == (0, 3)
    # free poses within the margin of a wall, found by walking free poses towards collision
    tight = []
    for p in q[got]:
        step = rng.normal(size=3)
        step *= 0.004 / np.linalg.norm(step)
        for _ in range(400):
            if not builder.is_free((p + step)[None])[0]:
                break
            p = p + step
        else:
            continue
        tight.append(p)
        if len(tight) == 12:
            break
    tight = np.array(tight)
    assert len(tight) >= 6 and builder.is_free(tight).all() and not builder.has_margin(tight).any()
    moved = planner.region_chain.free_object_poses(tight)
    assert builder.has_margin(moved).all()
    assert np.abs(moved - tight).max() <= 0.2 + 1e-12   # within the largest sampling box (0.1 m, 0.2 rad)
