"""The paper's Appendix B program on a chain of cubic Bezier segments of q = (x_r1, x_r2, x_o, theta_o).

Per segment k, each robot's control points lie in its base region and the object's in its object region, so the
whole segment does (convex hull property). Linear: regions, q(0) = q0, zero end velocities, the goal position (and
yaw when given), C1 continuity (6e, 6f), the formation's yaw window. Nonlinear at ``samples`` points per segment:
reach annulus (6b, 6c), formation radius (6d) and a base-to-base separation. Cost: L + V + S + w_F F.

Solve feasibility first (SNOPT), then the full cost from that solution; callers retry with other warm starts or
IPOPT. Every solve has a time cap.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from runtime.planning.bezier import Chain, basis, quadratic_energy
from runtime.planning.formation import SEPARATION_BOUND, SEPARATION_POWER, PairFormation

W_FORMATION = 20.0  # w_F of (6a)


class SegmentRegions(NamedTuple):
    """The regions one segment's control points must lie in: ``(A, b)`` for each robot (R^2) and the object
    (x, y, yaw), the object's already shifted to the yaw branch the path uses."""

    robots: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    object: tuple[np.ndarray, np.ndarray]


class NlpOptions(NamedTuple):
    samples: int = 10                # constraint samples per segment (both ends included)
    segment_duration: float = 1.0    # [s] of every segment (time is re-parameterised later by Ruckig)
    polish: bool = False             # second solve with the full cost (slow: off until it is made fast)
    time_limit: float = 5.0          # [s] per solve (IPOPT honours it; SNOPT stops at its iteration limits)
    major_iterations: int = 300
    minor_iterations: int = 4000
    solver: str = "snopt"            # or "ipopt"


class NlpResult(NamedTuple):
    success: bool
    chain: Chain | None
    solver: str
    status: str
    seconds: float


def _rot_apply(theta: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R(theta) p and d/dtheta R(theta) p for theta (n,), p (2,): shapes (n, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    Rp = np.stack([c * p[0] - s * p[1], s * p[0] + c * p[1]], axis=-1)
    dRp = np.stack([-Rp[:, 1], Rp[:, 0]], axis=-1)
    return Rp, dRp


class PairConstraints:
    """Values and Jacobians of the nonlinear constraints at configurations q (n, 7): 5 rows per configuration:
    reach^2 of robot 1 and 2, formation distance^2 of robot 1 and 2, separation measure."""

    def __init__(self, formation: PairFormation):
        self.f = formation
        r_min, r_max = formation.reach
        rc = formation.formation_radius
        self.lower = np.array([r_min**2, r_min**2, -np.inf, -np.inf, SEPARATION_BOUND])
        self.upper = np.array([r_max**2, r_max**2, rc[0] ** 2, rc[1] ** 2, np.inf])

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(values (n, 5), jacobian (n, 5, 7))."""
        n = len(q)
        val = np.empty((n, 5))
        jac = np.zeros((n, 5, 7))
        o, th = q[:, 4:6], q[:, 6]
        for i in range(2):
            r = q[:, 2 * i:2 * i + 2]
            for row, p in ((i, self.f.p_object_grasp[i]), (2 + i, self.f.p_object_base[i])):
                Rp, dRp = _rot_apply(th, p)
                e = r - o - Rp
                val[:, row] = np.einsum("nd,nd->n", e, e)
                jac[:, row, 2 * i:2 * i + 2] = 2 * e
                jac[:, row, 4:6] = -2 * e
                jac[:, row, 6] = -2 * np.einsum("nd,nd->n", e, dRp)
        # separation as a p-norm of the offset in footprint units (well scaled, unlike its p-th power)
        d = q[:, 0:2] - q[:, 2:4]
        L, W = self.f.base_box
        P = SEPARATION_POWER
        u, v = d[:, 0] / L, d[:, 1] / W
        norm = np.maximum((u**P + v**P) ** (1.0 / P), 1e-12)
        val[:, 4] = norm
        gx = (u / norm) ** (P - 1) / L
        gy = (v / norm) ** (P - 1) / W
        jac[:, 4, 0], jac[:, 4, 1], jac[:, 4, 2], jac[:, 4, 3] = gx, gy, -gx, -gy
        return val, jac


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


def solve_chain(formation: PairFormation, regions: list[SegmentRegions], warm: np.ndarray,
                goal_xy: tuple[float, float], goal_yaw: float | None, options: NlpOptions = NlpOptions()) -> NlpResult:
    """Solve for a chain of ``len(regions)`` segments from the warm-start control points (M, 4, 7)."""
    from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

    t_start = time.perf_counter()
    M = len(regions)
    h = options.segment_duration
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(M * 4 * 7, "c")
    C = X.reshape(M, 4, 7)
    q0 = formation.q0

    # linear: start at rest, continuity, goal at rest
    prog.AddLinearEqualityConstraint(np.eye(7), q0, C[0, 0])
    prog.AddLinearEqualityConstraint(np.eye(7), q0, C[0, 1])
    I7 = np.eye(7)
    for k in range(M - 1):
        prog.AddLinearEqualityConstraint(np.hstack([I7, -I7]), np.zeros(7), np.concatenate([C[k, 3], C[k + 1, 0]]))
        prog.AddLinearEqualityConstraint(np.hstack([I7, -I7, -I7, I7]), np.zeros(7),
                                         np.concatenate([C[k, 3], C[k, 2], C[k + 1, 1], C[k + 1, 0]]))
    prog.AddLinearEqualityConstraint(np.eye(2), np.asarray(goal_xy, dtype=float), C[M - 1, 3, 4:6])
    if goal_yaw is not None:
        prog.AddLinearEqualityConstraint(np.eye(1), np.array([goal_yaw]), C[M - 1, 3, 6:7])
    prog.AddLinearEqualityConstraint(np.hstack([I7, -I7]), np.zeros(7), np.concatenate([C[M - 1, 3], C[M - 1, 2]]))

    # linear: regions and the yaw window
    for k, reg in enumerate(regions):
        for j in range(4):
            for i in range(2):
                A, b = reg.robots[i]
                prog.AddLinearConstraint(A, np.full(len(b), -np.inf), b, C[k, j, 2 * i:2 * i + 2])
            A, b = reg.object
            prog.AddLinearConstraint(A, np.full(len(b), -np.inf), b, C[k, j, 4:7])
            if formation.max_yaw_change < math.pi:
                prog.AddBoundingBoxConstraint(q0[6] - formation.max_yaw_change, q0[6] + formation.max_yaw_change,
                                              C[k, j, 6])

    # nonlinear: annulus, formation, separation at samples of every segment
    cons = PairConstraints(formation)
    s = np.linspace(0.0, 1.0, options.samples)
    B = basis(s, h)[0]
    lb = np.tile(cons.lower, len(s))
    ub = np.tile(cons.upper, len(s))

    def segment_constraint(x: np.ndarray):
        c = x.reshape(4, 7)
        q = B @ c
        val, jq = cons.evaluate(q)
        # d val[n, r] / d c[j, d] = jq[n, r, d] * B[n, j]
        J = np.einsum("nrd,nj->nrjd", jq, B).reshape(len(s) * 5, 28)
        return val.ravel(), J

    for k in range(M):
        prog.AddConstraint(_autodiff_wrap(segment_constraint), lb, ub, C[k].ravel())

    x0 = np.asarray(warm, dtype=float).ravel()
    prog.SetInitialGuess(X, x0)
    solver_name = options.solver
    solver = SnoptSolver() if solver_name == "snopt" else IpoptSolver()
    opts = SolverOptions()
    if solver_name == "snopt":
        sid = SnoptSolver.id()
        opts.SetOption(sid, "Major iterations limit", options.major_iterations)
        opts.SetOption(sid, "Iterations limit", options.minor_iterations)
        opts.SetOption(sid, "Major feasibility tolerance", 1e-7)
        opts.SetOption(sid, "Time limit", options.time_limit)  # honoured by SNOPT >= 7.7; iterations cap the rest
    else:
        iid = IpoptSolver.id()
        opts.SetOption(iid, "max_iter", options.major_iterations)   # the cap that does not depend on load
        opts.SetOption(iid, "max_cpu_time", options.time_limit)
        opts.SetOption(iid, "print_level", 0)
        opts.SetOption(iid, "tol", 1e-7)
        opts.SetOption(iid, "constr_viol_tol", 1e-7)
    result = solver.Solve(prog, x0, opts)
    if not result.is_success():
        return NlpResult(False, None, solver_name, str(result.get_solution_result()), time.perf_counter() - t_start)
    x_feas = result.GetSolution(X)
    if not options.polish:
        return NlpResult(True, Chain(x_feas.reshape(M, 4, 7), h), solver_name, "feasible",
                         time.perf_counter() - t_start)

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
            Rp, dRp = _rot_apply(th, p_bases[i])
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
