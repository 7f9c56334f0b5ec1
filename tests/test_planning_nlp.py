"""The App. B NLP's vectorised formulation (runtime/planning/nlp.py): values and sparse Jacobians against finite
differences and the first per-segment evaluation, the chain map's equalities, and its verdicts on small problems (a
rigid translation that must be feasible, a base boxed in that must be infeasible); the NLP stage
(runtime/planning/nlp_stage.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.bezier import basis
from cograsp.runtime.planning.formation import pair_formation
from cograsp.runtime.planning.nlp import (
    ChainConstraints,
    ChainMap,
    NlpOptions,
    PairConstraints,
    SegmentRegions,
    _group_constraint,
    solve_chain,
)
from cograsp.runtime.planning.nlp_stage import NlpProblem, solve_stage
from cograsp.runtime.scene.tasks import load_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def formation():
    """The lab bar held at both ends from outside (the pair test_planning plans end-first through the passage)."""
    situation = load_task(CONFIGS / "tasks/lab_bar_straight.yaml").situation
    c = sample_grasp_candidates(situation)
    i = int(np.flatnonzero((c.grasp_index == 3) & (c.sample_index == 0))[0])
    j = int(np.flatnonzero((c.grasp_index == 7) & (c.sample_index == 30))[0])
    return pair_formation(situation, c, i, j)


def _random_chain(formation, M: int, seed: int, scale: float = 0.15) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return formation.q0[None, None, :] + rng.normal(scale=scale, size=(M, 4, 7))


def _old_segment(formation, c: np.ndarray, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """The first formulation's per-segment evaluation: values (5 S,) and dense Jacobian (5 S, 28)."""
    B = basis(np.linspace(0.0, 1.0, samples))[0]
    val, jq = PairConstraints(formation).evaluate(B @ c)
    return val.ravel(), np.einsum("nrd,nj->nrjd", jq, B).reshape(samples * 5, 28)


def test_vectorised_rows_match_the_per_segment_evaluation(formation):
    C = _random_chain(formation, 6, seed=0)
    cons = ChainConstraints(formation, np.linspace(0.0, 1.0, 10))
    values, _ = cons.evaluate(C)
    dense = cons.dense_jacobian(C)
    for k in range(len(C)):
        old_val, old_jac = _old_segment(formation, C[k], 10)
        np.testing.assert_allclose(values[k], old_val, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dense[k], old_jac, rtol=1e-12, atol=1e-12)
    # the declared pattern holds every nonzero of the dense Jacobian, and only entries that can be nonzero
    mask = np.zeros((cons.rows_per_segment, 28), dtype=bool)
    mask[cons.rows, cons.cols] = True
    old = np.array([_old_segment(formation, C[k], 10)[1] for k in range(len(C))])
    assert not np.any(old[:, ~mask]), "a nonzero outside the declared sparsity pattern"
    assert cons.nnz < 0.75 * mask.size


def test_vectorised_jacobian_matches_finite_differences(formation):
    C = _random_chain(formation, 3, seed=1)
    cons = ChainConstraints(formation, np.linspace(0.0, 1.0, 10)[1:])
    dense = cons.dense_jacobian(C)
    eps = 1e-7
    for j in range(4):
        for d in range(7):
            dC = np.zeros_like(C)
            dC[:, j, d] = eps
            fd = (cons.evaluate(C + dC)[0] - cons.evaluate(C - dC)[0]) / (2 * eps)
            np.testing.assert_allclose(fd, dense[:, :, 7 * j + d], rtol=1e-5, atol=1e-5)


def test_chain_map_keeps_start_rest_continuity_and_goal_rest(formation):
    M = 5
    chain = ChainMap.build(M, formation.q0)
    z = np.random.default_rng(3).normal(size=chain.nz)
    C = chain.control_points(z)
    assert chain.nz == 7 * (2 * M - 1)
    np.testing.assert_allclose(C[0, 0], formation.q0)
    np.testing.assert_allclose(C[0, 1], formation.q0)
    np.testing.assert_allclose(C[1:, 0], C[:-1, 3])                          # C0 (6e)
    np.testing.assert_allclose(C[1:, 1] - C[1:, 0], C[:-1, 3] - C[:-1, 2])   # C1 (6f)
    np.testing.assert_allclose(C[-1, 2], C[-1, 3])
    # a chain that already keeps them maps back to itself
    np.testing.assert_allclose(chain.free_points(C), z, atol=1e-10)
    # a broken one (chords of a path) gets the nearest chain that keeps them
    broken = C.copy()
    broken[2, 1] += 0.3
    fixed = chain.control_points(chain.free_points(broken))
    np.testing.assert_allclose(fixed[1:, 1] - fixed[1:, 0], fixed[:-1, 3] - fixed[:-1, 2], atol=1e-12)
    assert np.abs(fixed - broken).max() < 0.3


def test_group_constraint_autodiff_applies_the_chain_map(formation):
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    M = 4
    chain = ChainMap.build(M, formation.q0)
    cons = ChainConstraints(formation, np.linspace(0.0, 1.0, 10)[1:])
    fun, columns, pattern = _group_constraint(cons, chain, 1, 2)
    z = chain.free_points(_random_chain(formation, M, seed=4))
    x = z[columns]
    ad = fun(InitializeAutoDiff(x))
    val, J = ExtractValue(ad).ravel(), ExtractGradient(ad)
    np.testing.assert_allclose(val, fun(x))
    eps = 1e-7
    for col in range(len(x)):
        dx = np.zeros(len(x))
        dx[col] = eps
        np.testing.assert_allclose((fun(x + dx) - fun(x - dx)) / (2 * eps), J[:, col], rtol=1e-5, atol=1e-5)
    mask = np.zeros(J.shape, dtype=bool)
    mask[tuple(np.array(pattern).T)] = True
    assert not np.any(J[~mask]), "a nonzero outside the declared sparsity pattern"
    # a seed other than the identity gets the chain rule
    S = np.random.default_rng(5).normal(size=(len(x), 3))
    seeded = fun(InitializeAutoDiff(x, S))
    np.testing.assert_allclose(ExtractGradient(seeded), J @ S, rtol=1e-9, atol=1e-9)


def _box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    d = len(lo)
    return np.vstack([np.eye(d), -np.eye(d)]), np.concatenate([hi, -lo])


def _translation_problem(formation, M: int = 4, dx: float = 1.0, robot1_room: float | None = None) -> NlpProblem:
    """Everything moves by ``dx`` along x, yaw fixed: feasible by a rigid translation. With ``robot1_room``, robot 1
    is boxed within that distance of its start: it cannot follow the object, infeasible."""
    q0 = formation.q0
    q_goal = q0 + np.r_[dx, 0, dx, 0, dx, 0, 0]
    segments = []
    for _ in range(M):
        lo, hi = np.minimum(q0, q_goal) - 0.4, np.maximum(q0, q_goal) + 0.4
        lo[6], hi[6] = q0[6] - 0.2, q0[6] + 0.2
        r1 = _box(lo[0:2], hi[0:2]) if robot1_room is None else _box(q0[0:2] - robot1_room, q0[0:2] + robot1_room)
        segments.append(SegmentRegions((r1, _box(lo[2:4], hi[2:4])), _box(lo[4:7], hi[4:7])))
    t = np.linspace(0.0, 1.0, M + 1)
    ends = q0 + t[:, None] * (q_goal - q0)
    warm = np.stack([np.stack([a, a + (b - a) / 3, a + 2 * (b - a) / 3, b]) for a, b in zip(ends[:-1], ends[1:])])
    warm[0, 1], warm[-1, 2] = warm[0, 0], warm[-1, 3]
    warm[:, 1:3] += np.random.default_rng(6).normal(scale=0.02, size=(M, 2, 7))  # not already the answer
    return NlpProblem(formation, segments, warm, (float(q_goal[4]), float(q_goal[5])), float(q0[6]), 0.0)


def _satisfies(problem: NlpProblem, C: np.ndarray, tol: float = 1e-5) -> bool:
    cons = ChainConstraints(problem.formation, np.linspace(0.0, 1.0, 40))
    values, _ = cons.evaluate(C)
    ok = np.all(values >= cons.lower - tol) and np.all(values <= cons.upper + tol)
    for k, seg in enumerate(problem.segments):
        for (A, b), dims in ((seg.robots[0], slice(0, 2)), (seg.robots[1], slice(2, 4)), (seg.object, slice(4, 7))):
            ok &= bool(np.all(C[k, :, dims] @ A.T <= b + tol))
    return bool(ok)


def test_the_nlp_solves_a_translation(formation):
    problem = _translation_problem(formation)
    res = solve_chain(problem.formation, problem.segments, problem.warm, problem.goal_xy, problem.goal_yaw,
                      NlpOptions())
    assert res.success, res.status
    C = res.chain.control_points
    np.testing.assert_allclose(C[0, 0], formation.q0, atol=1e-6)
    np.testing.assert_allclose(C[-1, 3, 4:7], [*problem.goal_xy, problem.goal_yaw], atol=1e-6)
    np.testing.assert_allclose(C[1:, 1] - C[1:, 0], C[:-1, 3] - C[:-1, 2], atol=1e-6)
    assert _satisfies(problem, C)


def test_the_nlp_rejects_a_boxed_in_base(formation):
    problem = _translation_problem(formation, robot1_room=0.1)
    res = solve_chain(problem.formation, problem.segments, problem.warm, problem.goal_xy, problem.goal_yaw,
                      NlpOptions())
    assert not res.success
    assert res.chain is None


def test_a_start_outside_its_region_is_infeasible_at_once(formation):
    problem = _translation_problem(formation)
    q0 = formation.q0
    far = _box(q0[0:2] + 1.0, q0[0:2] + 2.0)           # robot 1's first region misses its start
    segments = [SegmentRegions((far, problem.segments[0].robots[1]), problem.segments[0].object)]
    segments += problem.segments[1:]
    res = solve_chain(formation, segments, problem.warm, problem.goal_xy, problem.goal_yaw, NlpOptions())
    assert not res.success
    assert "start" in res.status
    assert res.seconds < 1.0


def test_irredundant_keeps_the_polytope_and_drops_faces():
    from cograsp.runtime.planning.nlp import irredundant

    A, b = _box([0.0, 0.0], [1.0, 2.0])
    A = np.vstack([A, [[np.sqrt(0.5), np.sqrt(0.5)]]])   # x + y <= 5: never binds in the box (x + y <= 3)
    b = np.concatenate([b, [5.0 * np.sqrt(0.5)]])
    A2, b2 = irredundant(A, b)
    assert len(A2) == 4
    pts = np.random.default_rng(7).uniform(-1.0, 3.0, size=(2000, 2))
    np.testing.assert_array_equal(np.all(pts @ A.T <= b, axis=1), np.all(pts @ A2.T <= b2 + 1e-12, axis=1))
    assert irredundant(A, b)[0] is A2      # remembered


def test_the_stage_stops_after_a_hopeless_attempt(formation):
    problem = _translation_problem(formation, robot1_room=0.1)
    attempts = (("snopt", False), ("snopt", True))
    every = solve_stage(None, problem, NlpOptions(stop_when_hopeless=False), attempts=attempts)
    first = solve_stage(None, problem, NlpOptions(), attempts=attempts)
    assert every.verdict == first.verdict == "nlp_infeasible"
    assert (every.attempts, first.attempts) == (2, 1)
    res = solve_chain(problem.formation, problem.segments, problem.warm, problem.goal_xy, problem.goal_yaw)
    assert res.hopeless and not res.success


def test_the_stage_verifies_a_translation_and_starts_nothing_after_its_deadline(formation):
    problem = _translation_problem(formation)
    situation = load_task(CONFIGS / "tasks/lab_bar_straight.yaml").situation
    late = solve_stage(situation, problem, deadline=0.0)
    assert (late.verdict, late.attempts, late.detail, late.chain) == ("time_limit", 0, "stopped after 0 attempts", None)
    first = solve_stage(None, problem, attempts=(("snopt", False),), recheck_samples=50,
                        solve=lambda *args: solve_chain(*args)._replace(success=False, chain=None))
    assert (first.verdict, first.attempts, first.statuses) == ("nlp_infeasible", 1, ["snopt: feasible"])


def test_the_region_budget_counts_regions_then_the_clock():
    from cograsp.runtime.planning.region_chain import NoRegionChain, RegionBudget

    budget = RegionBudget(base=1, object=0, deadline=math.inf, time_limit=15.0)
    budget.spend("base")
    with pytest.raises(NoRegionChain, match="base regions: this pair's budget of new regions is spent"):
        budget.spend("base")
    with pytest.raises(NoRegionChain, match="object regions"):
        budget.spend("object")
    late = RegionBudget(3, 3, deadline=0.0, time_limit=15.0)
    with pytest.raises(NoRegionChain, match="this pair's 15 s for growing regions ran out"):
        late.spend("object")
    assert late.left == {"base": 3, "object": 3}
    assert RegionBudget.for_pair(15.0, deadline=0.0).deadline == 0.0
