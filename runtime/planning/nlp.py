"""The paper's Appendix B program on a chain of cubic Bezier segments of q = (x_r1, x_r2, x_o, theta_o).

Per segment k, each robot's control points lie in its base region and the object's in its object region, so the
whole segment does (convex hull property). Linear: regions, q(0) = q0, zero end velocities, the goal position (and
yaw when given), C1 continuity (6e, 6f), the formation's yaw window. Nonlinear at ``samples`` points per segment:
reach annulus (6b, 6c), formation radius (6d) and a base-to-base separation. Cost: L + V + S + w_F F.

Solve feasibility first (SNOPT), then the full cost from that solution; callers retry with other warm starts or
IPOPT (``cograsp.runtime.planning.nlp_stage``). Every solve has a time cap.

The variables are the chain's free points (:class:`ChainMap`), so q(0) = q0, the rest conditions and C0/C1
continuity hold by construction; the regions and the yaw window are one sparse linear constraint without repeated
rows or redundant faces, the goal a bound; the nonlinear rows of all samples are evaluated at once
(:class:`ChainConstraints`) with a declared sparse Jacobian, two segments per Drake callback. (The first
formulation, one dense callback per segment, and the full-cost polish live in bench/nlp_per_segment.py.)
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from cograsp.runtime.planning.bezier import Chain, basis
from cograsp.runtime.planning.formation import SEPARATION_BOUND, SEPARATION_POWER, PairFormation, separation_measure


class SegmentRegions(NamedTuple):
    """The regions one segment's control points must lie in: ``(A, b)`` for each robot (R^2) and the object
    (x, y, yaw), the object's already shifted to the yaw branch the path uses."""

    robots: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    object: tuple[np.ndarray, np.ndarray]


class NlpOptions(NamedTuple):
    samples: int = 10                # constraint samples per segment (both ends included)
    segment_duration: float = 1.0    # [s] of every segment (time is re-parameterised later by Ruckig)
    time_limit: float = 5.0          # [s] per solve (IPOPT honours it; SNOPT stops at its iteration limits)
    # SNOPT's caps. Measured on the 68 NLP inputs of 600 seeded pairs (300 each of the training bar and the L-panel),
    # both warm starts: the 120 feasible solves took at most 8 major and 370 minor iterations (and never entered
    # elastic mode); the 16 failing ones 10-300 and 97-4000, none of them feasible from any start or solver. Planner 6
    # lowered the caps from 30 / 2000: on the 75 NLP inputs of the first 1500 seeded pairs of each bench task, 20 /
    # 1000 lost no verified pair and halved the median time to an infeasible verdict (0.66 -> 0.38 s on the bar,
    # 0.60 -> 0.31 s on the L-panel; docs/benchmarks.md).
    major_iterations: int = 20
    minor_iterations: int = 1000     # SNOPT's "Iterations limit": minor iterations of the whole solve
    ipopt_iterations: int = 300
    # end the NLP stage after a failed attempt that is NlpResult.hopeless (solve_stage; the planner's attempt loop
    # needs a hook for it): measured, no such input was verified by a later start or solver
    stop_when_hopeless: bool = True
    solver: str = "snopt"            # or "ipopt"


class NlpResult(NamedTuple):
    """Attributes:
        success: the solver found a point of the chain program (the caller re-checks it).
        chain: that chain, or None.
        solver, status: who solved and how it ended.
        seconds: building and solving [s].
        infeasible: the attempt ended with the solver's own infeasibility exit (SNOPT: the linear rows are
            infeasible or the nonlinear infeasibilities were minimised above zero; IPOPT: infeasibility detected),
            or q0 alone violates a row; False for iteration limits and other failures.
    """

    success: bool
    chain: Chain | None
    solver: str
    status: str
    seconds: float
    infeasible: bool = False

    @property
    def hopeless(self) -> bool:
        """The attempt failed by the solver's infeasibility exit or by using its whole iteration budget (a feasible
        SNOPT solve used at most a quarter of either cap in the measurements behind ``NlpOptions``), rather than by
        a numerical failure that another start might not meet."""
        return not self.success and (self.infeasible or self.status == "SolutionResult.kIterationLimit")


def rotated_point(theta: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R(theta) p and d/dtheta R(theta) p for theta (n,), p (2,): shapes (n, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    Rp = np.stack([c * p[0] - s * p[1], s * p[0] + c * p[1]], axis=-1)
    dRp = np.stack([-Rp[:, 1], Rp[:, 0]], axis=-1)
    return Rp, dRp


def _separation(d: np.ndarray, base_box: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measure (n,), d/d(dx) (n,), d/d(dy) (n,)) of the base separation for offsets d (n, 2) = robot 1 - robot 2:
    the p-norm of the offset in footprint units (``formation.separation_measure``; well scaled, unlike its p-th
    power)."""
    L, W = base_box
    norm = np.maximum(separation_measure(d[:, 0], d[:, 1], base_box), 1e-12)
    P = SEPARATION_POWER
    return norm, (d[:, 0] / L / norm) ** (P - 1) / L, (d[:, 1] / W / norm) ** (P - 1) / W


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
                Rp, dRp = rotated_point(th, p)
                e = r - o - Rp
                val[:, row] = np.einsum("nd,nd->n", e, e)
                jac[:, row, 2 * i:2 * i + 2] = 2 * e
                jac[:, row, 4:6] = -2 * e
                jac[:, row, 6] = -2 * np.einsum("nd,nd->n", e, dRp)
        val[:, 4], gx, gy = _separation(q[:, 0:2] - q[:, 2:4], self.f.base_box)
        jac[:, 4, 0], jac[:, 4, 1], jac[:, 4, 2], jac[:, 4, 3] = gx, gy, -gx, -gy
        return val, jac


class ChainConstraints:
    """The nonlinear rows of a whole chain, vectorised over every segment and sample, with an analytic sparse
    Jacobian.

    Rows of segment k, at its samples s_n (n < S, s in [0, 1]), ordered (n, r) with the 5 rows
    r of :class:`PairConstraints`. A row depends on the control points of its own segment only, and of those only
    on the coordinates its configuration row uses (robot i and the object for reach and formation, both robots for
    the separation) and only on the control points whose Bernstein weight at s_n is not zero: ``rows``, ``cols``
    give that pattern within one segment's 28 variables (index 7 j + d of control point j, coordinate d)."""

    #: coordinates of q each of the 5 rows depends on, in the order their derivatives are stored
    DIMS = ((0, 1, 4, 5, 6), (2, 3, 4, 5, 6), (0, 1, 4, 5, 6), (2, 3, 4, 5, 6), (0, 1, 2, 3))

    def __init__(self, formation: PairFormation, s: np.ndarray, h: float = 1.0):
        self.pair = PairConstraints(formation)
        self.s = np.asarray(s, dtype=float)
        samples = self.samples = len(self.s)
        self.B = basis(self.s, h)[0]  # (S, 4)
        self.rows_per_segment = 5 * samples
        self.lower = np.tile(self.pair.lower, samples)
        self.upper = np.tile(self.pair.upper, samples)
        f = formation
        # rows 0..3: points whose distance from a robot's centre is bounded: grasp 1, grasp 2, base 1, base 2
        self._points = np.array([f.p_object_grasp[0], f.p_object_grasp[1], f.p_object_base[0], f.p_object_base[1]])
        self._robot_cols = np.array([[0, 1], [2, 3], [0, 1], [2, 3]])
        self._box = np.asarray(f.base_box, dtype=float)
        # the pattern: every (sample n, row r, derivative slot t of row r, control point j) with B[n, j] != 0
        rows, cols, slot, weight = [], [], [], []
        offsets = np.cumsum([0] + [len(d) for d in self.DIMS])
        for n in range(samples):
            for r, dims in enumerate(self.DIMS):
                for t, d in enumerate(dims):
                    for j in range(4):
                        if self.B[n, j] != 0.0:
                            rows.append(5 * n + r)
                            cols.append(7 * j + d)
                            slot.append(n * offsets[-1] + offsets[r] + t)
                            weight.append(n * 4 + j)
        self.rows, self.cols = np.array(rows), np.array(cols)
        self._slot, self._weight = np.array(slot), np.array(weight)
        self._slots_per_sample = int(offsets[-1])

    @property
    def nnz(self) -> int:
        """Structural nonzeros of one segment's Jacobian (of 5 S x 28)."""
        return len(self.rows)

    def _derivatives(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (n, 5) and the derivatives along ``DIMS`` (n, 24) at configurations q (n, 7)."""
        th = q[:, 6]
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        P = self._points
        Rp = np.stack([c * P[:, 0] - s * P[:, 1], s * P[:, 0] + c * P[:, 1]], axis=-1)  # (n, 4, 2)
        e = q[:, self._robot_cols] - q[:, None, 4:6] - Rp                                 # (n, 4, 2)
        val = np.empty((len(q), 5))
        val[:, :4] = np.einsum("nkd,nkd->nk", e, e)
        der = np.empty((len(q), 4, 5))
        der[:, :, 0:2] = 2 * e
        der[:, :, 2:4] = -2 * e
        # d(R p)/dtheta = perp(R p) = (-(R p)_y, (R p)_x)
        der[:, :, 4] = -2 * (e[:, :, 1] * Rp[:, :, 0] - e[:, :, 0] * Rp[:, :, 1])
        val[:, 4], gx, gy = _separation(q[:, 0:2] - q[:, 2:4], self._box)
        out = np.empty((len(q), self._slots_per_sample))
        out[:, :20] = der.reshape(len(q), 20)
        out[:, 20], out[:, 21], out[:, 22], out[:, 23] = gx, gy, -gx, -gy
        return val, out

    def evaluate(self, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Control points C (M, 4, 7) -> (values (M, 5 S), Jacobian nonzeros (M, nnz) at ``rows``, ``cols``)."""
        M = len(C)
        q = np.einsum("nj,mjd->mnd", self.B, C).reshape(M * self.samples, 7)
        val, der = self._derivatives(q)
        der = der.reshape(M, -1)
        jac = der[:, self._slot] * self.B.ravel()[self._weight]
        return val.reshape(M, -1), jac

    def dense_jacobian(self, C: np.ndarray) -> np.ndarray:
        """(M, 5 S, 28) per-segment Jacobians (for tests and the AutoDiff interface)."""
        _, jac = self.evaluate(C)
        out = np.zeros((len(C), self.rows_per_segment, 28))
        out[:, self.rows, self.cols] = jac
        return out


class ChainMap(NamedTuple):
    """Control points as an affine map of the free points: C.ravel() = T z + c0 (M 4 7,).

    The linear equalities of the chain are met by construction: C_0^(0) = C_1^(0) = q0 (start at rest),
    C_0^(k) = P_(k-1) (C0, 6e), C_1^(k) = 2 P_(k-1) - D_(k-1) (C1, 6f), C_2^(k) = D_k, C_3^(k) = P_k, and
    C_2^(M-1) = P_(M-1) (rest at the goal). Free: P_0..P_(M-1) (blocks 0..M-1), D_0..D_(M-2) (blocks M..2M-2),
    7 coordinates each: z (7 (2M - 1),)."""

    T: object           # scipy.sparse.csr_matrix (28 M, nz)
    c0: np.ndarray      # (28 M,)
    segments: int

    @property
    def nz(self) -> int:
        return self.T.shape[1]

    @classmethod
    def build(cls, M: int, q0: np.ndarray) -> ChainMap:
        from scipy.sparse import csr_matrix, kron

        Tb = np.zeros((4 * M, 2 * M - 1))   # point-level coefficients: rows (k, j), columns free blocks
        cb = np.zeros(4 * M)                # 1 where the point is q0
        P, D = (lambda k: k), (lambda k: M + k)
        for k in range(M):
            if k == 0:
                cb[0] = cb[1] = 1.0
            else:
                Tb[4 * k, P(k - 1)] = 1.0
                Tb[4 * k + 1, P(k - 1)] = 2.0
                Tb[4 * k + 1, D(k - 1)] = -1.0
            Tb[4 * k + 2, D(k) if k < M - 1 else P(k)] = 1.0
            Tb[4 * k + 3, P(k)] = 1.0
        T = csr_matrix(kron(csr_matrix(Tb), np.eye(7)))
        return cls(T, np.kron(cb, np.asarray(q0, dtype=float)), M)

    def control_points(self, z: np.ndarray) -> np.ndarray:
        """(M, 4, 7) from z (nz,)."""
        return (self.T @ z + self.c0).reshape(self.segments, 4, 7)

    def free_points(self, C: np.ndarray) -> np.ndarray:
        """z (nz,) whose chain is closest to control points C (M, 4, 7) in least squares: a warm start that breaks C1
        continuity gets the nearest chain that keeps it (for chords of a path: Catmull-Rom tangents)."""
        from scipy.sparse.linalg import spsolve

        T = self.T.tocsc()
        return spsolve((T.T @ T).tocsc(), T.T @ (np.asarray(C, dtype=float).ravel() - self.c0))


def _group_constraint(cons: ChainConstraints, chain: ChainMap, first: int, count: int):
    """A Drake constraint on the free variables that segments ``first`` .. ``first + count - 1`` use: (function for
    float and AutoDiffXd input, the free columns it takes, its sparsity pattern [(row, column)])."""
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    R = cons.rows_per_segment
    S = cons.samples
    rows = slice(28 * first, 28 * (first + count))
    T_all = chain.T[rows]
    columns = np.unique(T_all.indices)
    T = T_all[:, columns].toarray()            # (28 count, n)
    c = chain.c0[rows]
    n = len(columns)
    N = count * S                              # configurations sampled by this group
    # q at every sample as an affine map of x: q.ravel() = Qx x + qc, with dq/dx (N, 7, n)
    Bq = np.kron(np.eye(count), np.kron(cons.B, np.eye(7)))   # (7 N, 28 count)
    Qx, qc = Bq @ T, Bq @ c
    dq_dx = Qx.reshape(N, 7, n)
    slots = np.array([7 * r + d for r, dims in enumerate(cons.DIMS) for d in dims])  # (24,) into (5, 7)
    eye = np.eye(n)

    def fun(x):
        if x.dtype != object:
            return cons._derivatives((Qx @ np.asarray(x, dtype=float) + qc).reshape(N, 7))[0].ravel()
        xv = ExtractValue(x).ravel()
        val, der = cons._derivatives((Qx @ xv + qc).reshape(N, 7))
        dval_dq = np.zeros((N, 35))
        dval_dq[:, slots] = der
        J = np.matmul(dval_dq.reshape(N, 5, 7), dq_dx).reshape(N * 5, n)   # chain rule, sample by sample
        dx = ExtractGradient(x)
        # the solvers seed x with the identity; anything else gets the chain rule
        if dx.shape != (n, n) or not np.array_equal(dx, eye):
            J = J @ dx
        return InitializeAutoDiff(val.ravel(), J).ravel()

    # the pattern: the segment pattern of ChainConstraints through the chain map
    blocks = np.arange(count)[:, None]
    flat = ((blocks * R + cons.rows[None, :]) * (28 * count) + blocks * 28 + cons.cols[None, :]).ravel()
    pattern_C = np.zeros((R * count, 28 * count), dtype=bool)
    pattern_C.flat[flat] = True
    r, k = np.nonzero(pattern_C.astype(float) @ (T != 0).astype(float))
    return fun, columns, list(zip(r.tolist(), k.tolist()))


SEGMENTS_PER_CONSTRAINT = 2  # nonlinear rows of this many segments share one Python callback (measured best)


def _unique_rows(A, lb: np.ndarray, ub: np.ndarray):
    """Drop repeated rows of a sparse system lb <= A z <= ub (a junction point lies in the same region twice when
    two segments share it): (A, lb, ub) with each distinct row once."""
    from scipy.sparse import csr_matrix

    A = csr_matrix(A)
    A.sum_duplicates()
    A.sort_indices()
    seen: dict[tuple, int] = {}
    keep = []
    for r in range(A.shape[0]):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        key = (A.indices[lo:hi].tobytes(), A.data[lo:hi].tobytes(), float(lb[r]), float(ub[r]))
        if key not in seen:
            seen[key] = r
            keep.append(r)
    keep = np.array(keep, dtype=int)
    return A[keep], lb[keep], ub[keep]


class _StartViolation(Exception):
    """A row that does not depend on any free variable (it holds at q0 only) is violated: infeasible at once."""


START_TOLERANCE = 1e-7  # rows fixed by q0 must hold to the solvers' feasibility tolerance


_IRREDUNDANT: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
_IRREDUNDANT_MAX = 4096  # regions remembered (a few KB each); a situation uses a few hundred


def irredundant(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same polytope {x : A x <= b} without its redundant faces (Drake's ``HPolyhedron.ReduceInequalities``:
    an LP per face), remembered by content: every region serves many control points and pairs. Grown regions
    carry faces of their domain box and of far obstacles that never bind; about a third of the rows go."""
    key = A.tobytes() + b.tobytes()
    hit = _IRREDUNDANT.get(key)
    if hit is None:
        from pydrake.geometry.optimization import HPolyhedron

        try:
            reduced = HPolyhedron(A, b).ReduceInequalities()
            hit = (np.array(reduced.A()), np.array(reduced.b()))
        except RuntimeError:  # keep the region as it is if the LPs fail
            hit = (A, b)
        if len(_IRREDUNDANT) >= _IRREDUNDANT_MAX:
            _IRREDUNDANT.clear()
        _IRREDUNDANT[key] = hit
    return hit


def _region_matrix(regions: list[SegmentRegions]):
    """(A (rows, 28 M) sparse, b) of every control point in its segment's regions (redundant faces dropped)."""
    from scipy.sparse import csr_matrix

    M = len(regions)
    index = np.arange(M * 28).reshape(M, 4, 7)
    blocks, b_all = [], []
    for k, reg in enumerate(regions):
        for (A, b), dims in ((reg.robots[0], slice(0, 2)), (reg.robots[1], slice(2, 4)), (reg.object, slice(4, 7))):
            A, b = irredundant(A, b)
            for j in range(4):
                blocks.append((A, index[k, j, dims]))
                b_all.append(b)
    rows = np.concatenate([np.repeat(np.arange(len(A)), A.shape[1]) for A, _ in blocks])
    offsets = np.cumsum([0] + [len(A) for A, _ in blocks])[:-1]
    rows = rows + np.repeat(offsets, [A.size for A, _ in blocks])
    cols = np.concatenate([np.tile(idx, len(A)) for A, idx in blocks])
    vals = np.concatenate([A.ravel() for A, _ in blocks])
    b_all = np.concatenate(b_all)
    return csr_matrix((vals, (rows, cols)), shape=(len(b_all), M * 28)), b_all


def _add_reduced(prog, z, chain: ChainMap, formation: PairFormation, regions: list[SegmentRegions], goal_xy,
                 goal_yaw, options: NlpOptions) -> None:
    """The feasibility program on the free points z: regions and the yaw window as sparse linear rows (repeats
    dropped), the goal as bounds, and the nonlinear rows of every segment at its samples after s = 0 (the s = 0
    sample of segment k is the s = 1 sample of segment k - 1; the chain's first is q0 itself)."""
    from scipy.sparse import csr_matrix

    M = chain.segments
    q0 = formation.q0
    T = chain.T
    # regions
    A, b = _region_matrix(regions)
    Az = csr_matrix(A @ T)
    bz = b - A @ chain.c0
    lb, ub = np.full(len(bz), -np.inf), bz
    # the yaw window on every control point
    if not formation.turns_freely:
        yaw_rows = np.arange(M * 4) * 7 + 6
        Ty = T[yaw_rows]
        Az = _vstack(Az, Ty)
        lb = np.concatenate([lb, np.full(len(yaw_rows), q0[6] + formation.yaw_range[0]) - chain.c0[yaw_rows]])
        ub = np.concatenate([ub, np.full(len(yaw_rows), q0[6] + formation.yaw_range[1]) - chain.c0[yaw_rows]])
    # rows without free variables hold at q0 or make the problem infeasible at once
    counts = np.diff(Az.indptr)
    fixed = counts == 0
    if np.any(lb[fixed] > START_TOLERANCE) or np.any(ub[fixed] < -START_TOLERANCE):
        raise _StartViolation("the start lies outside its first segment's regions or the yaw window")
    Az, lb, ub = Az[~fixed], lb[~fixed], ub[~fixed]
    # a row on one variable with coefficient 1 is a bound
    Az, lb, ub = _unique_rows(Az, lb, ub)
    counts = np.diff(Az.indptr)
    single = (counts == 1) & (Az.data[np.minimum(Az.indptr[:-1], len(Az.data) - 1)] == 1.0)
    if single.any():
        var = Az.indices[Az.indptr[:-1][single]]
        prog.AddBoundingBoxConstraint(lb[single], ub[single], z[var])
    general = ~single
    prog.AddLinearConstraint(Az[general].tocsc(), lb[general], ub[general], z)
    # the goal: bounds on the last junction point
    last = 7 * (M - 1)
    prog.AddBoundingBoxConstraint(np.asarray(goal_xy, dtype=float), np.asarray(goal_xy, dtype=float),
                                  z[last + 4:last + 6])
    if goal_yaw is not None:
        prog.AddBoundingBoxConstraint(goal_yaw, goal_yaw, z[last + 6])
    # nonlinear rows; q0's own rows are fixed: check them once
    s_all = np.linspace(0.0, 1.0, options.samples)
    pair = PairConstraints(formation)
    v0 = pair.evaluate(q0[None, :])[0][0]
    if np.any(v0 < pair.lower - START_TOLERANCE) or np.any(v0 > pair.upper + START_TOLERANCE):
        raise _StartViolation("the start violates the reach annulus, the formation or the separation")
    cons = ChainConstraints(formation, s_all[1:], options.segment_duration)
    k = 0
    while k < M:
        g = min(SEGMENTS_PER_CONSTRAINT, M - k)
        fun, columns, pattern = _group_constraint(cons, chain, k, g)
        binding = prog.AddConstraint(fun, np.tile(cons.lower, g), np.tile(cons.upper, g), z[columns])
        binding.evaluator().SetGradientSparsityPattern(pattern)
        k += g


def _vstack(A, B):
    from scipy.sparse import csr_matrix, vstack

    return csr_matrix(vstack([A, B]))


def build_program(formation: PairFormation, regions: list[SegmentRegions], goal_xy: tuple[float, float],
                  goal_yaw: float | None, options: NlpOptions = NlpOptions()):
    """(MathematicalProgram, its variables z, ChainMap) of the feasibility problem on the free points z of a
    :class:`ChainMap`. Raises ``_StartViolation`` when q0 alone violates a row."""
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    chain = ChainMap.build(len(regions), formation.q0)
    z = prog.NewContinuousVariables(chain.nz, "z")
    _add_reduced(prog, z, chain, formation, regions, goal_xy, goal_yaw, options)
    return prog, z, chain


def solver_options(options: NlpOptions):
    from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

    opts = SolverOptions()
    if options.solver == "snopt":
        sid = SnoptSolver.id()
        opts.SetOption(sid, "Major iterations limit", options.major_iterations)
        opts.SetOption(sid, "Iterations limit", options.minor_iterations)
        opts.SetOption(sid, "Major feasibility tolerance", 1e-7)
        opts.SetOption(sid, "Time limit", options.time_limit)  # honoured by SNOPT >= 7.7; iterations cap the rest
    else:
        iid = IpoptSolver.id()
        opts.SetOption(iid, "max_iter", options.ipopt_iterations)   # the cap that does not depend on load
        opts.SetOption(iid, "max_cpu_time", options.time_limit)
        opts.SetOption(iid, "print_level", 0)
        opts.SetOption(iid, "tol", 1e-7)
        opts.SetOption(iid, "constr_viol_tol", 1e-7)
    return opts


def solve_program(prog, variables, x0: np.ndarray, options: NlpOptions) -> tuple[np.ndarray | None, str, bool]:
    """Solve ``prog`` with ``options.solver`` from ``x0``: (the solution, or None when the solver failed, its
    status, whether it ended with the solver's infeasibility exit)."""
    from pydrake.solvers import IpoptSolver, SnoptSolver, SolutionResult

    prog.SetInitialGuess(variables, x0)
    solver = SnoptSolver() if options.solver == "snopt" else IpoptSolver()
    result = solver.Solve(prog, x0, solver_options(options))
    if not result.is_success():
        code = result.get_solution_result()
        return None, str(code), code == SolutionResult.kInfeasibleConstraints
    return result.GetSolution(variables), "feasible", False


def solve_chain(formation: PairFormation, regions: list[SegmentRegions], warm: np.ndarray,
                goal_xy: tuple[float, float], goal_yaw: float | None, options: NlpOptions = NlpOptions()) -> NlpResult:
    """Solve for a chain of ``len(regions)`` segments from the warm-start control points (M, 4, 7)."""
    t_start = time.perf_counter()
    try:
        prog, z, chain = build_program(formation, regions, goal_xy, goal_yaw, options)
    except _StartViolation as exc:
        return NlpResult(False, None, options.solver, f"infeasible at the start: {exc}",
                         time.perf_counter() - t_start, True)
    x, status, infeasible = solve_program(prog, z, chain.free_points(np.asarray(warm, dtype=float)), options)
    if x is None:
        return NlpResult(False, None, options.solver, status, time.perf_counter() - t_start, infeasible)
    return NlpResult(True, Chain(chain.control_points(x), options.segment_duration), options.solver, status,
                     time.perf_counter() - t_start)
