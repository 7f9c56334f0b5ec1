"""The planner's C1 chain smoothed into a C4 path (quintic B-spline) within a bounded distance of it.

The chain's cubic segments meet with equal velocity but not equal acceleration, so along the path the curvature
steps at every junction and the axes' jerk there is unbounded at any speed. A penalised least-squares fit of a
quintic B-spline to the path by (weighted) arc length sigma -- knots every ``KNOT`` m, a penalty on the third
differences of the coefficients (the path's jerk by sigma) -- removes the steps. The ends are held exactly.

Every sample of the fit stays within the tolerances of the planner's path at the same sigma: bases and object
(x, y) within ``tolerance`` [m], object yaw within ``yaw_tolerance`` [rad], and (local smoothing) no base's offset
from the object changed by more than ``FORMATION_SHARE`` of ``tolerance`` (the formation bends that little).
The same-parameter distance bounds the distance to the path from above, so the fit stays at least that close to
what the planner verified. Two ways to meet them (``smoothing``):

* ``"local"`` (the default): each sample has its own weight in the fit. It starts from a very stiff spline (a large
  penalty, equal weights) and raises the weights where a sample breaks a tolerance, and a little around it, until
  none does. Each corner of the path then gets as much of the tolerance as it needs, and the straight stretches
  between them stay stiff. On the bench's planner paths (staircases of corners of many sizes) the jerk-limited
  timing is 1.1-1.7x quicker than with one weight for the whole path. It is not always quicker: where all corners
  are alike, one weight suits them all, and the weights piled on a few samples pin the stiff spline there (a
  synthetic staircase in the tests: 4 % slower).
* ``"uniform"``: one weight for the whole path, the largest penalty (bisection on a log scale) that keeps every
  sample within the position and yaw tolerances; the tightest corner sets how stiff the whole path may be. It is
  also the fallback where the local re-weighting does not settle (from any of ``LOCAL_LAMBDAS`` within
  ``LOCAL_ITERATIONS``) or cannot (the closest fit breaks the local fit's tolerances halfway between samples or
  in the bend): then it is exactly the smoothing as it was, which bounds the bend by none and checks the samples
  only (``fit`` measures all).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.ndimage import maximum_filter1d
from scipy.sparse.linalg import splu

from cograsp.runtime.errors import TimingError
from cograsp.runtime.timing.path import ArcPath, PathPoints

DEGREE = 5
KNOT = 0.02            # [m] of arc length between knots (halved, down to MIN_KNOT, if no fit is close enough)
MIN_KNOT = 0.005       # [m]
SAMPLE = 0.0025        # [m] of arc length between the path points fitted (checked there and halfway between)
LAMBDA_RANGE = (-8.0, 4.0)   # log10 of the penalty weights searched ("uniform")
BISECTIONS = 14
FORMATION_SHARE = 0.6  # a base's offset from the object may change by this share of the tolerance (1.2 mm at 2 mm:
                       # the most the uniform fit bent the formation on the bench paths)
SMOOTHINGS = ("local", "uniform")
LOCAL_LAMBDAS = (7.0, -1.0)  # log10 of the penalty weight of the local fit, against a sample weight of 1 to start
                       # with: the stiff start (on the bar path 5 is 5 % slower, 9 no quicker), and a soft one
                       # where the stiff re-weighting does not settle (weights of 1e20 and more: the bar path at 1 mm)
LOCAL_ITERATIONS = 40  # re-weightings at most from each start (the bench paths at 2 mm settle after 9-20)
LOCAL_GAIN = 2.0       # the weights rise as this power of the excess (the error of a lone sample falls about as
                       # 1 / weight; 1 settles no more often on the bench paths and takes twice as long)
LOCAL_AIM = 0.9        # a sample that breaks a tolerance has its weight raised as if to bring it to this share
LOCAL_SPREAD = 9        # [samples] (22.5 mm) a raised weight also raises its neighbours' within this window
POINT_AXES = ((0, 1), (2, 3), (4, 5))   # base 1, base 2 and object (x, y) in q
YAW_AXIS = 6


class Fit(NamedTuple):
    """Attributes:
        position: largest distance [m] of the fit from the path at the same sigma, over bases and object.
        yaw: largest object yaw difference [rad].
        formation: largest change [m] of a base's offset from the object (how far the formation bends).
    """

    position: float
    yaw: float
    formation: float


def _errors(q_fit: np.ndarray, q_path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample (each (n,)): position, yaw and formation-bend error of a fit (n, D) against the path (n, D)."""
    r = q_fit - q_path
    if r.shape[1] < 7:
        zero = np.zeros(len(r))
        return np.abs(r).max(axis=1), zero, zero
    pos = np.max([np.hypot(r[:, ax], r[:, ay]) for ax, ay in POINT_AXES], axis=0)
    bend = np.max([np.hypot(r[:, 2 * i] - r[:, 4], r[:, 2 * i + 1] - r[:, 5]) for i in range(2)], axis=0)
    return pos, np.abs(r[:, YAW_AXIS]), bend


def fit_error(q_fit: np.ndarray, q_path: np.ndarray) -> Fit:
    """Distances between two (n, D) formation paths at the same parameters."""
    pos, yaw, bend = _errors(q_fit, q_path)
    return Fit(float(pos.max(initial=0.0)), float(yaw.max(initial=0.0)), float(bend.max(initial=0.0)))


class _Tolerances(NamedTuple):
    position: float
    yaw: float
    formation: float

    def shares(self, q_fit: np.ndarray, q_path: np.ndarray) -> np.ndarray:
        """(n,) the largest share of a tolerance each sample uses (above 1: broken)."""
        pos, yaw, bend = _errors(q_fit, q_path)
        return np.maximum.reduce([pos / self.position, yaw / self.yaw, bend / self.formation])


class _SplineFit:
    """The fitting problem on one knot spacing: path samples y_check (2n - 1, D) at x_check (2n - 1,), the even
    ones fitted (y (n, D) at x (n,)) by quintic B-spline coefficients c, the tolerances checked at all of them."""

    def __init__(self, x_check: np.ndarray, y_check: np.ndarray, knot: float):
        x, y = x_check[0::2], y_check[0::2]
        L = x[-1]
        inner = np.linspace(0.0, L, max(int(np.ceil(L / knot)), 1) + 1)
        self.t = np.r_[[0.0] * DEGREE, inner, [L] * DEGREE]
        n = len(self.t) - DEGREE - 1
        self.B = BSpline.design_matrix(x, self.t, DEGREE).tocsr()
        self.B_check = BSpline.design_matrix(x_check, self.t, DEGREE).tocsr()
        self.y_check = y_check
        D = sp.diags([-1.0, 3.0, -3.0, 1.0], [0, 1, 2, 3], shape=(n - 3, n), dtype=float).tocsc()
        self.DtD = (D.T @ D).tocsc()
        self.BtB = (self.B.T @ self.B).tocsc()
        self.y, self.n = y, n
        self.free = np.arange(1, n - 1)

    def solve(self, log_lam: float, w: np.ndarray | None = None) -> np.ndarray:
        """Coefficients (n, D) minimising sum w |B c - y|^2 + 10^log_lam |third differences of c|^2, with the
        end coefficients on the path's ends (a clamped spline starts and ends on them)."""
        n, free, y = self.n, self.free, self.y
        if w is None:
            BtWB, BtWy = self.BtB, self.B.T @ y
        else:
            Bw = self.B.multiply(w[:, None]).tocsr()
            BtWB, BtWy = (self.B.T @ Bw).tocsc(), Bw.T @ y
        M = (BtWB + 10.0**log_lam * self.DtD).tocsc()
        c = np.zeros((n, y.shape[1]))
        c[0], c[-1] = y[0], y[-1]
        rhs = BtWy[free] - M[free][:, [0, n - 1]] @ c[[0, n - 1]]
        c[free] = splu(M[free][:, free].tocsc()).solve(rhs)
        return c

    def spline(self, c: np.ndarray) -> BSpline:
        return BSpline(self.t, c, DEGREE)

    def shares(self, c: np.ndarray, tol: _Tolerances, halfway: bool = True) -> np.ndarray:
        """(n,) the largest share of a tolerance at each sample (and halfway to its neighbours)."""
        if not halfway:
            return tol.shares(self.B @ c, self.y_check[0::2])
        at = tol.shares(self.B_check @ c, self.y_check)
        return np.maximum.reduce([at[0::2], np.r_[0.0, at[1::2]], np.r_[at[1::2], 0.0]])

    def fit(self, c: np.ndarray) -> Fit:
        return fit_error(self.B_check @ c, self.y_check)


def _uniform(problem: _SplineFit, tol: _Tolerances) -> np.ndarray:
    """The stiffest fit with one weight for all samples that keeps within the tolerances at the fitted samples (the
    closest one is known to); as the timing did before the local fit, so it is the benchmarks' baseline."""
    lo, hi = LAMBDA_RANGE
    c_lo = problem.solve(lo)
    c_hi = problem.solve(hi)
    if problem.shares(c_hi, tol, halfway=False).max() <= 1.0:
        return c_hi
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        c_mid = problem.solve(mid)
        if problem.shares(c_mid, tol, halfway=False).max() <= 1.0:
            lo, c_lo = mid, c_mid
        else:
            hi = mid
    return c_lo


def _local(problem: _SplineFit, tol: _Tolerances) -> np.ndarray | None:
    """The first fit of the re-weighting that keeps within the tolerances (weights only rise, so the first is the
    stiffest of them), from the stiffest start of ``LOCAL_LAMBDAS`` that gets there within ``LOCAL_ITERATIONS``;
    None if none does."""
    for log_lam in LOCAL_LAMBDAS:
        w = np.ones(len(problem.y))
        for _ in range(LOCAL_ITERATIONS):
            c = problem.solve(log_lam, w)
            share = problem.shares(c, tol)
            if share.max() <= 1.0:
                return c
            w *= maximum_filter1d(np.maximum(share / LOCAL_AIM, 1.0), LOCAL_SPREAD) ** LOCAL_GAIN
    return None


class SmoothPath:
    """q(sigma) as a quintic B-spline over the arc length [0, L] of ``arc``; ``fit`` says how close it stays."""

    def __init__(self, arc: ArcPath, tolerance: float, yaw_tolerance: float, smoothing: str = "local"):
        if smoothing not in SMOOTHINGS:
            raise TimingError(f"smoothing: {smoothing!r} is not allowed (allowed: {', '.join(SMOOTHINGS)})")
        self.arc = arc
        self.length = arc.length
        L = arc.length
        x_check = np.linspace(0.0, L, 2 * max(int(np.ceil(L / SAMPLE)), 8) + 1)
        y_check = arc.path.at(arc.s_of(x_check)).q
        # the uniform fit is the one before the local one existed: it never bounded the bend, nor checked halfway
        uniform = _Tolerances(tolerance, yaw_tolerance, np.inf)
        local = _Tolerances(tolerance, yaw_tolerance, FORMATION_SHARE * tolerance)
        knot = KNOT
        while True:
            problem = _SplineFit(x_check, y_check, knot)
            c_closest = problem.solve(LAMBDA_RANGE[0])
            near = problem.shares(c_closest, uniform, halfway=False).max() <= 1.0
            if near or knot / 2 < MIN_KNOT:
                break
            knot /= 2
        if not near:
            closest = problem.fit(c_closest)
            raise TimingError(f"path: no smooth path within {tolerance * 1e3:.2f} mm of the planner's path (the "
                              f"closest fit, knots {knot * 1e3:.0f} mm apart, strays {closest.position * 1e3:.2f} "
                              f"mm, yaw {closest.yaw:.2e} rad)")
        c = None
        if smoothing == "local" and problem.shares(c_closest, local).max() <= 1.0:   # else no local fit can be
            c = _local(problem, local)
        self.smoothing = smoothing if c is not None else "uniform"
        if c is None:
            c = _uniform(problem, uniform)
        self.spline = problem.spline(c)
        self.knot = knot
        self.fit = problem.fit(c)
        self._d = [self.spline.derivative(r) for r in (1, 2, 3)]

    def at(self, sigma: np.ndarray) -> PathPoints:
        """q and its first three derivatives by sigma at sigma (n,), clipped to [0, L]."""
        sigma = np.clip(np.atleast_1d(np.asarray(sigma, dtype=float)), 0.0, self.length)
        return PathPoints(sigma, self.spline(sigma), *(d(sigma) for d in self._d))
