"""The NLP's first formulation and the full-cost polish, kept to measure the runtime's NLP against (bench/nlp.py).

* ``solve_chain`` here has the signature of ``cograsp.runtime.planning.nlp.solve_chain`` (so ``solve_stage`` takes it)
  and poses the same constraints the first way: every control point a variable (M 4 7,), every chain equality (start,
  rest, C0/C1 continuity, the goal) a constraint, one small linear constraint per region and control point, and one
  Python callback per segment with a dense 28-column Jacobian.
* ``polish``: a second solve with the full cost L + V + S + w_F F of (6a) from a feasible chain (17 s on the lab
  bar: not used by the planner).
"""

from __future__ import annotations

import time

import numpy as np

from cograsp.runtime.planning.bezier import Chain, basis, quadratic_energy
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.nlp import (
    NlpOptions,
    NlpResult,
    PairConstraints,
    SegmentRegions,
    rotated_point,
    solve_program,
    solver_options,
)

W_FORMATION = 20.0  # w_F of (6a)


def _autodiff_wrap(fun_value_jac, scalar: bool = False):
    """Turn ``x (n,) -> (value (m,), jacobian (m, n))`` into a callable Drake accepts for float and AutoDiffXd
    (a scalar for costs when ``scalar``)."""
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    def wrapped(x):
        if x.dtype == object:
            xv = ExtractValue(x).ravel()
            dx = ExtractGradient(x)
            v, J = fun_value_jac(xv)
            out = InitializeAutoDiff(v, J @ dx).ravel()
            return out[0] if scalar else out
        v = fun_value_jac(np.asarray(x, dtype=float))[0]
        return float(v[0]) if scalar else v

    return wrapped


def _add_linear_per_segment(prog, C, formation: PairFormation, regions: list[SegmentRegions], goal_xy,
                            goal_yaw) -> None:
    """The reference formulation's linear rows: one small constraint per condition and control point."""
    M = len(regions)
    q0 = formation.q0
    I7 = np.eye(7)
    prog.AddLinearEqualityConstraint(I7, q0, C[0, 0])
    prog.AddLinearEqualityConstraint(I7, q0, C[0, 1])
    for k in range(M - 1):
        prog.AddLinearEqualityConstraint(np.hstack([I7, -I7]), np.zeros(7), np.concatenate([C[k, 3], C[k + 1, 0]]))
        prog.AddLinearEqualityConstraint(np.hstack([I7, -I7, -I7, I7]), np.zeros(7),
                                         np.concatenate([C[k, 3], C[k, 2], C[k + 1, 1], C[k + 1, 0]]))
    prog.AddLinearEqualityConstraint(np.eye(2), np.asarray(goal_xy, dtype=float), C[M - 1, 3, 4:6])
    if goal_yaw is not None:
        prog.AddLinearEqualityConstraint(np.eye(1), np.array([goal_yaw]), C[M - 1, 3, 6:7])
    prog.AddLinearEqualityConstraint(np.hstack([I7, -I7]), np.zeros(7), np.concatenate([C[M - 1, 3], C[M - 1, 2]]))
    for k, reg in enumerate(regions):
        for j in range(4):
            for i in range(2):
                A, b = reg.robots[i]
                prog.AddLinearConstraint(A, np.full(len(b), -np.inf), b, C[k, j, 2 * i:2 * i + 2])
            A, b = reg.object
            prog.AddLinearConstraint(A, np.full(len(b), -np.inf), b, C[k, j, 4:7])
            if not formation.turns_freely:
                prog.AddBoundingBoxConstraint(q0[6] + formation.yaw_range[0], q0[6] + formation.yaw_range[1],
                                              C[k, j, 6])


def _add_nonlinear_per_segment(prog, C, formation: PairFormation, options: NlpOptions) -> None:
    """The reference formulation's nonlinear rows: one Python callback per segment, dense 28-column Jacobian."""
    cons = PairConstraints(formation)
    s = np.linspace(0.0, 1.0, options.samples)
    B = basis(s, options.segment_duration)[0]
    lb = np.tile(cons.lower, len(s))
    ub = np.tile(cons.upper, len(s))

    def segment_constraint(x: np.ndarray):
        c = x.reshape(4, 7)
        q = B @ c
        val, jq = cons.evaluate(q)
        # d val[n, r] / d c[j, d] = jq[n, r, d] * B[n, j]
        J = np.einsum("nrd,nj->nrjd", jq, B).reshape(len(s) * 5, 28)
        return val.ravel(), J

    for k in range(len(C)):
        prog.AddConstraint(_autodiff_wrap(segment_constraint), lb, ub, C[k].ravel())


def build_program(formation: PairFormation, regions: list[SegmentRegions], goal_xy: tuple[float, float],
                  goal_yaw: float | None, options: NlpOptions = NlpOptions()):
    """(MathematicalProgram, its variables (M 4 7,)) of the feasibility problem with the chain's equalities as
    constraints."""
    from pydrake.solvers import MathematicalProgram

    M = len(regions)
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(M * 4 * 7, "c")
    C = X.reshape(M, 4, 7)
    _add_linear_per_segment(prog, C, formation, regions, goal_xy, goal_yaw)
    _add_nonlinear_per_segment(prog, C, formation, options)
    return prog, X


def solve_chain(formation: PairFormation, regions: list[SegmentRegions], warm: np.ndarray,
                goal_xy: tuple[float, float], goal_yaw: float | None, options: NlpOptions = NlpOptions(),
                polish: bool = False) -> NlpResult:
    """Solve the first formulation from the warm-start control points (M, 4, 7); ``polish``: then the full cost."""
    t_start = time.perf_counter()
    M = len(regions)
    prog, X = build_program(formation, regions, goal_xy, goal_yaw, options)
    x, status, infeasible = solve_program(prog, X, np.asarray(warm, dtype=float).ravel(), options)
    if x is None:
        return NlpResult(False, None, options.solver, status, time.perf_counter() - t_start, infeasible)
    C_feas = x.reshape(M, 4, 7)
    if not polish:
        return NlpResult(True, Chain(C_feas, options.segment_duration), options.solver, status,
                         time.perf_counter() - t_start)
    return _polish(formation, regions, C_feas, goal_xy, goal_yaw, options, t_start)


def _polish(formation, regions, C_feas, goal_xy, goal_yaw, options, t_start) -> NlpResult:
    """The full cost (L + V + S + w_F F) from a feasible chain, on the per-segment program."""
    from pydrake.solvers import IpoptSolver, SnoptSolver

    M = len(regions)
    h = options.segment_duration
    solver_name = options.solver
    solver = SnoptSolver() if solver_name == "snopt" else IpoptSolver()
    opts = solver_options(options)
    prog, X = build_program(formation, regions, goal_xy, goal_yaw, options)
    C = X.reshape(M, 4, 7)
    x_feas = C_feas.ravel()
    # full cost from the feasible solution: V and S exactly (quadratic), L and F by quadrature
    QV = quadratic_energy(h, 1)
    QS = quadratic_energy(h, 2)
    Qseg = np.kron(QV + QS, np.eye(7))  # acts on c[k] flattened row-major (j, d): kron over j x d
    for k in range(M):
        prog.AddQuadraticCost(2 * Qseg, np.zeros(28), C[k].ravel(), is_convex=True)
    sq, wq = np.polynomial.legendre.leggauss(6)
    sq = 0.5 * (sq + 1.0)
    wq = 0.5 * wq * h
    _, dBq, _ = basis(sq, h)
    Bq = basis(sq, h)[0]
    p_bases = formation.p_object_base

    def segment_cost(x: np.ndarray):
        c = x.reshape(4, 7)
        q, dq = Bq @ c, dBq @ c
        speed = np.sqrt(np.einsum("nd,nd->n", dq, dq) + 1e-6)
        value = float(wq @ speed)
        grad_dq = (wq / speed)[:, None] * dq
        th, dth = q[:, 6], dq[:, 6]
        grad_q = np.zeros_like(q)
        for i in range(2):
            Rp, dRp = rotated_point(th, p_bases[i])
            # rigid-body velocity of the base's attachment point: x_o' + theta' * perp(R p)
            e = dq[:, 2 * i:2 * i + 2] - dq[:, 4:6] - dth[:, None] * dRp
            value += W_FORMATION * float(wq @ np.einsum("nd,nd->n", e, e))
            ge = 2 * W_FORMATION * wq[:, None] * e
            grad_dq[:, 2 * i:2 * i + 2] += ge
            grad_dq[:, 4:6] -= ge
            grad_dq[:, 6] -= np.einsum("nd,nd->n", ge, dRp)
            # d(perp(R p))/dtheta = -R p
            grad_q[:, 6] += np.einsum("nd,nd->n", ge, dth[:, None] * Rp)
        g = dBq.T @ grad_dq + Bq.T @ grad_q
        return np.array([value]), g.reshape(1, 28)

    for k in range(M):
        prog.AddCost(_autodiff_wrap(segment_cost, scalar=True), C[k].ravel())
    result2 = solver.Solve(prog, x_feas, opts)
    if result2.is_success():
        return NlpResult(True, Chain(result2.GetSolution(X).reshape(M, 4, 7), h), solver_name, "optimal",
                         time.perf_counter() - t_start)
    # the polish failed: the feasible solution still stands
    return NlpResult(True, Chain(x_feas.reshape(M, 4, 7), h), solver_name, "feasible (polish: "
                     f"{result2.get_solution_result()})", time.perf_counter() - t_start)
