"""A jerk-limited speed profile along a smooth path, and the path parameter sampled from it in time.

With b(sigma) = sigma_dot^2 and q' = dq/dsigma (q'', q''' likewise) an axis moves with

    dq/dt = q' sqrt(b),   d^2q/dt^2 = q'' b + q' b' / 2,   d^3q/dt^3 = sqrt(b) (q''' b + 3/2 q'' b' + 1/2 q' b''),

so the velocity and acceleration limits are linear in b on a grid (b' and b'' by differences), and the jerk limit
is linear once sqrt(b) is fixed. ``speed_profile`` maximises b under all three as a short sequence of linear
programs (HiGHS, through scipy): each bounds sqrt(b) by a cap that b may not exceed, so every solution meets the
jerk limit it was given; the cap follows the last solution (x 1.3) and the quickest solution is kept. A start or a
stop at rest is singular in b (sqrt(b) -> 0); there ``sample_profile`` joins the rest states to the profile with a
1-DoF Ruckig trajectory on sigma (jerk-limited, time-optimal), and between the joins it interpolates sigma(t) by
quintic Hermite pieces through the grid's (sigma, sigma_dot, sigma_ddot), so sigma_ddot is continuous.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import ruckig
import scipy.sparse as sp
from scipy.interpolate import BPoly, CubicSpline
from scipy.optimize import Bounds, LinearConstraint, milp

from runtime.errors import TimingError
from runtime.timing.limits import AxisLimits
from runtime.timing.smoothing import SmoothPath

GRID_STEP = 0.005     # [m] of arc length between grid points
ITERATIONS = 2        # linear programs with the jerk limit after the one without
CAP_GROWTH = 1.3      # the next program's cap on b: this times the last solution
REST_JERK = 0.5       # share of the sigma jerk (at the path's steepest axis) the profile assumes from rest, leaving
                      # Ruckig's joins (at the full share) room to reach its state without backing up
SDOT_CAP = 30.0       # [1/s] bound where no limited axis moves
JOIN = 0.03           # [m] of arc length at each end that Ruckig times (from and to rest)


class Profile(NamedTuple):
    """Attributes:
        sigma: (n,) grid [m] of arc length; b: (n,) sigma_dot^2 at the grid [m^2/s^2] (0 at both ends).
        duration: [s] by the grid (sum of 2 dsigma / (sqrt(b_k) + sqrt(b_k+1))).
        a_sigma, j_sigma: bounds on |sigma_ddot|, |sigma_dddot| that keep the steepest axis within its limits.
    """

    sigma: np.ndarray
    b: np.ndarray
    duration: float
    a_sigma: float
    j_sigma: float


def _duration(b: np.ndarray, step: float) -> float:
    root = np.sqrt(np.maximum(b, 0.0))
    return float(np.sum(2.0 * step / np.maximum(root[1:] + root[:-1], 1e-12)))


def speed_profile(path: SmoothPath, limits: AxisLimits) -> Profile:
    """The profile on ``path`` within ``limits`` (already scaled to the share to use; inf = unlimited axis)."""
    lim = np.isfinite(limits.velocity) & np.isfinite(limits.acceleration)
    n_int = max(int(np.ceil(path.length / GRID_STEP)), 4)
    sigma = np.linspace(0.0, path.length, n_int + 1)
    step = float(sigma[1] - sigma[0])
    p = path.at(sigma)
    q1, q2, q3 = p.dq[:, lim], p.ddq[:, lim], p.dddq[:, lim]
    V, A = limits.velocity[lim], limits.acceleration[lim]
    J = np.where(np.isfinite(limits.jerk[lim]), limits.jerk[lim], 1e9)
    n, axes = len(sigma), int(lim.sum())

    steep = np.maximum(np.abs(q1).max(axis=0), 1e-9)
    a_sigma, j_sigma = float(np.min(A / steep)), float(np.min(J / steep))
    with np.errstate(divide="ignore"):
        ub = np.where(np.abs(q1) > 1e-9, (V / np.abs(q1)) ** 2, np.inf).min(axis=1)
        by_jerk = np.where(np.abs(q3) > 1e-9, (J / np.abs(q3)) ** (2.0 / 3.0), np.inf).min(axis=1)
    # from rest with |sigma_dddot| <= j: sigma = j t^3 / 6, so b <= j^2 / 4 (6 sigma / j)^(4/3)
    j_rest = REST_JERK * j_sigma
    rest = j_rest**2 / 4.0 * (6.0 * np.minimum(sigma, path.length - sigma).clip(0.0) / j_rest) ** (4.0 / 3.0)
    ub = np.minimum(np.minimum(ub, rest), SDOT_CAP**2)
    ub[0] = ub[-1] = 0.0

    # acceleration at both ends of each interval, with that interval's sigma_ddot = (b_k+1 - b_k) / (2 step)
    k = np.arange(n - 1)
    rows, cols, vals = [], [], []
    for i in range(axes):
        for at in (0, 1):
            r = (2 * i + at) * (n - 1) + k
            kk = k + at
            rows += [r, r, r]
            cols += [kk, k + 1, k]
            vals += [q2[kk, i], q1[kk, i] / (2 * step), -q1[kk, i] / (2 * step)]
    n_acc = 2 * axes * (n - 1)
    # jerk at interior points: b' central, b'' second differences
    m = np.arange(1, n - 1)
    for i in range(axes):
        r = n_acc + i * (n - 2) + (m - 1)
        rows += [r, r, r]
        cols += [m - 1, m, m + 1]
        vals += [-0.75 * q2[m, i] / step + 0.5 * q1[m, i] / step**2,
                 q3[m, i] - q1[m, i] / step**2,
                 0.75 * q2[m, i] / step + 0.5 * q1[m, i] / step**2]
    n_rows = n_acc + axes * (n - 2)
    M = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, n))
    a_rows = np.repeat(A, 2 * (n - 1))
    cost = -np.ones(n)

    free = milp(cost, constraints=[LinearConstraint(M[:n_acc], -a_rows, a_rows)], bounds=Bounds(0.0, ub))
    if free.x is None:
        raise TimingError(f"path: no speed profile within the velocity and acceleration limits ({free.message})")
    b_va = np.clip(free.x, 0.0, ub)
    cap = np.minimum(b_va, by_jerk)
    best = None
    for _ in range(ITERATIONS):
        j_rows = np.repeat(J, n - 2) / np.tile(np.sqrt(np.maximum(cap[1:-1], 1e-12)), axes)
        res = milp(cost, constraints=[LinearConstraint(M, np.r_[-a_rows, -j_rows], np.r_[a_rows, j_rows])],
                   bounds=Bounds(0.0, cap))
        if res.x is not None:
            b = np.clip(res.x, 0.0, cap)
            d = _duration(b, step)
            if best is None or d < best[0]:
                best = (d, b)
            cap = np.minimum(np.minimum(b_va, 1.5 * by_jerk), CAP_GROWTH * b + 1e-5)
    if best is None:
        raise TimingError("path: no speed profile within the jerk limits (every linear program failed)")
    return Profile(sigma, best[1], best[0], a_sigma, j_sigma)


class _Join(NamedTuple):
    traj: ruckig.Trajectory
    duration: float


def _join(start: tuple[float, float, float], end: tuple[float, float, float], v_max: float, a_max: float,
          j_max: float) -> _Join:
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [start[0]], [start[1]], [start[2]]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [end[0]], [end[1]], [end[2]]
    inp.max_velocity = [max(v_max, abs(start[1]), abs(end[1])) * 1.0001 + 1e-9]
    inp.max_acceleration = [max(a_max, abs(start[2]), abs(end[2])) * 1.0001 + 1e-9]
    inp.max_jerk = [j_max]
    traj = ruckig.Trajectory(1)
    try:
        ruckig.Ruckig(1).calculate(inp, traj)
    except ruckig.RuckigError as exc:
        raise TimingError(f"path: Ruckig could not join the profile to rest: {exc}") from exc
    ext = traj.position_extrema[0]
    if ext.min < min(start[0], end[0]) - 1e-6 or ext.max > max(start[0], end[0]) + 1e-6:
        raise TimingError(f"path: Ruckig's join between {start[0]:.4f} and {end[0]:.4f} along the path leaves it "
                          f"({ext.min:.4f} to {ext.max:.4f})")
    return _Join(traj, float(traj.duration))


class Scaling:
    """sigma(t) of a profile: Ruckig from rest, Hermite pieces through the grid, Ruckig to rest."""

    def __init__(self, profile: Profile):
        s, b = profile.sigma, profile.b
        step = float(s[1] - s[0])
        root = np.sqrt(b)
        acc = 0.5 * CubicSpline(s, b)(s, 1)   # sigma_ddot = b' / 2, from a twice-differentiable b
        ia = min(max(int(np.ceil(JOIN / step)), 1), len(s) // 3)
        ib = len(s) - 1 - ia
        v_max = float(root.max())
        self.start = _join((0.0, 0.0, 0.0), (s[ia], root[ia], acc[ia]), float(root[:ia + 1].max()),
                           profile.a_sigma, profile.j_sigma)
        self.end = _join((s[ib], root[ib], acc[ib]), (s[-1], 0.0, 0.0), float(root[ib:].max()),
                         profile.a_sigma, profile.j_sigma)
        dt = 2.0 * step / np.maximum(root[ia + 1:ib + 1] + root[ia:ib], 1e-12)
        self.t_mid = np.r_[0.0, np.cumsum(dt)] + self.start.duration
        self.mid = BPoly.from_derivatives(self.t_mid, np.c_[s[ia:ib + 1], root[ia:ib + 1], acc[ia:ib + 1]])
        self.length = float(s[-1])
        self.duration = float(self.t_mid[-1] + self.end.duration)
        self.v_max = v_max

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sigma, sigma_dot) at times t (n,) [s], clipped to [0, duration]."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        sig, vel = np.zeros(len(t)), np.zeros(len(t))
        first, last = t < self.t_mid[0], t > self.t_mid[-1]
        mid = ~first & ~last
        sig[mid], vel[mid] = self.mid(t[mid]), self.mid(t[mid], 1)
        for sel, join, t0 in ((first, self.start, 0.0), (last, self.end, self.t_mid[-1])):
            for k in np.flatnonzero(sel):
                p, v, _ = join.traj.at_time(min(t[k] - t0, join.duration))
                sig[k], vel[k] = p[0], v[0]
        return np.clip(sig, 0.0, self.length), vel
