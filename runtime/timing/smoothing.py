"""The planner's C1 chain smoothed into a C4 path (quintic B-spline) within a bounded distance of it.

The chain's cubic segments meet with equal velocity but not equal acceleration, so along the path the curvature
steps at every junction and the axes' jerk there is unbounded at any speed. A penalised least-squares fit of a
quintic B-spline to the path by (weighted) arc length sigma -- knots every ``KNOT`` m, a penalty on the third
differences of the coefficients (the path's jerk by sigma) -- removes the steps. The penalty weight is the largest
one (by bisection on a log scale) that keeps every point of the fit within ``tolerance`` of the planner's path at
the same sigma (bases and object (x, y) [m], object yaw [rad]); the ends are held exactly. The same-parameter
distance bounds the distance to the path from above, so the fit stays at least that close to what the planner
verified.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.sparse.linalg import splu

from runtime.errors import TimingError
from runtime.timing.path import ArcPath, PathPoints

DEGREE = 5
KNOT = 0.02            # [m] of arc length between knots (halved, down to MIN_KNOT, if no fit is close enough)
MIN_KNOT = 0.005       # [m]
SAMPLE = 0.0025        # [m] of arc length between the path points fitted (and checked)
LAMBDA_RANGE = (-8.0, 4.0)   # log10 of the penalty weights searched
BISECTIONS = 14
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


def fit_error(q_fit: np.ndarray, q_path: np.ndarray) -> Fit:
    """Distances between two (n, 7) formation paths at the same parameters."""
    r = q_fit - q_path
    if r.shape[1] < 7:
        return Fit(float(np.abs(r).max(initial=0.0)), 0.0, 0.0)
    pos = max(float(np.hypot(r[:, ax], r[:, ay]).max()) for ax, ay in POINT_AXES)
    form = max(float(np.hypot(r[:, 2 * i] - r[:, 4], r[:, 2 * i + 1] - r[:, 5]).max()) for i in range(2))
    return Fit(pos, float(np.abs(r[:, YAW_AXIS]).max()), form)


class SmoothPath:
    """q(sigma) as a quintic B-spline over the arc length [0, L] of ``arc``; ``fit`` says how close it stays."""

    def __init__(self, arc: ArcPath, tolerance: float, yaw_tolerance: float):
        self.arc = arc
        self.length = arc.length
        L = arc.length
        x = np.linspace(0.0, L, max(int(np.ceil(L / SAMPLE)), 8) + 1)
        y = arc.path.at(arc.s_of(x)).q
        knot = KNOT
        while True:
            spline, fit = self._fit(x, y, knot, tolerance, yaw_tolerance)
            if spline is not None or knot / 2 < MIN_KNOT:
                break
            knot /= 2
        if spline is None:
            raise TimingError(f"path: no smooth path within {tolerance * 1e3:.2f} mm of the planner's path (the "
                              f"closest fit, knots {knot * 1e3:.0f} mm apart, strays {fit.position * 1e3:.2f} mm, "
                              f"yaw {fit.yaw:.2e} rad)")
        self.spline = spline
        self.knot = knot
        self.fit = fit
        self._d = [spline.derivative(r) for r in (1, 2, 3)]

    @staticmethod
    def _fit(x, y, knot, tolerance, yaw_tolerance):
        """(spline, Fit) of the smoothest fit within the tolerances, or (None, Fit of the closest one)."""
        L = x[-1]
        inner = np.linspace(0.0, L, max(int(np.ceil(L / knot)), 1) + 1)
        t = np.r_[[0.0] * DEGREE, inner, [L] * DEGREE]
        n = len(t) - DEGREE - 1
        B = BSpline.design_matrix(x, t, DEGREE).tocsc()
        D = sp.diags([-1.0, 3.0, -3.0, 1.0], [0, 1, 2, 3], shape=(n - 3, n), dtype=float).tocsc()
        BtB, DtD, Bty = (B.T @ B).tocsc(), (D.T @ D).tocsc(), B.T @ y
        free = np.arange(1, n - 1)

        def solve(log_lam):
            M = (BtB + 10.0**log_lam * DtD).tocsc()
            c = np.zeros((n, y.shape[1]))
            c[0], c[-1] = y[0], y[-1]   # a clamped spline starts and ends on its end coefficients
            rhs = Bty[free] - M[free][:, [0, n - 1]] @ c[[0, n - 1]]
            c[free] = splu(M[free][:, free].tocsc()).solve(rhs)
            return c, fit_error(B @ c, y)

        def ok(f: Fit) -> bool:
            return f.position <= tolerance and f.yaw <= yaw_tolerance

        lo, hi = LAMBDA_RANGE
        c_lo, f_lo = solve(lo)
        if not ok(f_lo):
            return None, f_lo
        c_hi, f_hi = solve(hi)
        if ok(f_hi):
            return BSpline(t, c_hi, DEGREE), f_hi
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            c_mid, f_mid = solve(mid)
            if ok(f_mid):
                lo, c_lo, f_lo = mid, c_mid, f_mid
            else:
                hi = mid
        return BSpline(t, c_lo, DEGREE), f_lo

    def at(self, sigma: np.ndarray) -> PathPoints:
        """q and its first three derivatives by sigma at sigma (n,), clipped to [0, L]."""
        sigma = np.clip(np.atleast_1d(np.asarray(sigma, dtype=float)), 0.0, self.length)
        return PathPoints(sigma, self.spline(sigma), *(d(sigma) for d in self._d))
