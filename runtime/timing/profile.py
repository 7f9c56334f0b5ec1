"""A jerk-limited speed profile along a smooth path, and the path parameter sampled from it in time.

With b(sigma) = sigma_dot^2 and q' = dq/dsigma (q'', q''' likewise) an axis moves with

    dq/dt = q' sqrt(b),   d^2q/dt^2 = q'' b + q' b' / 2,   d^3q/dt^3 = sqrt(b) (q''' b + 3/2 q'' b' + 1/2 q' b''),

so the velocity and acceleration limits are linear in b on a grid (b' and b'' by differences), and the jerk limit
is linear once sqrt(b) is fixed. ``speed_profile`` maximises b under all three by linear programs
(``SpeedProgram``; HiGHS, through scipy; ``ITERATIONS`` of them, one by default): each takes sqrt(b) at a cap that b
may not exceed, so every solution meets the jerk limit it was given; the next cap follows the last solution (x 1.3)
and the quickest solution is kept. The grid is graded by a rough estimate of the speed, so that its points lie
about ``TIME_STEP`` of motion apart. A start or a stop at rest is singular in b (sqrt(b) -> 0); there
``Scaling`` joins the rest states to the profile with a 1-DoF Ruckig trajectory on sigma (jerk-limited,
time-optimal), and between the joins it interpolates sigma(t) by quintic Hermite pieces through the grid's
(sigma, sigma_dot, sigma_ddot), so sigma_ddot is continuous.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import ruckig
import scipy.sparse as sp
from scipy.interpolate import CubicSpline
from scipy.optimize import Bounds, LinearConstraint, milp

from cograsp.runtime.errors import TimingError
from cograsp.runtime.timing.limits import AxisLimits
from cograsp.runtime.timing.smoothing import SmoothPath

PRE_STEP = 0.0025    # [m] of arc length between the points that estimate the speed for the grid
TIME_STEP = 0.024     # [s] of motion between grid points, at a rough estimate of the speed there (measured on 12
                      # transports of the training set at the mission's limits: 0.016 s is 0-0.2 % quicker for 1.4x
                      # the compute, 0.032 s 3-12 % slower; what the grid misses between its points, the local
                      # slow-down of ``time_path`` takes up)
MIN_STEP, MAX_STEP = 0.00025, 0.01   # [m] bounds on the grid's steps (the smooth path's knots are 20 mm apart)
GRID_BRAKE = 0.5      # share of the sigma acceleration the grid's speed estimate brakes and speeds up at
ITERATIONS = 1        # linear programs (a second, capped near the first's solution, is 0.4-1.6 % quicker for
                      # twice the compute: measured on the same 12 transports)
CAP_GROWTH = 1.3      # the next program's cap on b: this times the last solution
REST_JERK = 0.5       # share of the sigma jerk (at the path's steepest axis) the profile assumes from rest, leaving
                      # Ruckig's joins (at the full share) room to reach its state without backing up
SDOT_CAP = 30.0       # [m/s] bound on sigma_dot where no limited axis moves
ENDS = (0, 1)         # the acceleration is bounded at both ends of each grid interval (at one end only, the 50 Hz
                      # output broke the limits by a few per cent)
STALL_SPEED = 1e-4    # [m/s] sigma_dot at two neighbouring grid points below which a solution stops inside the path
JOIN = 0.03           # [m] of arc length at each end that Ruckig times (from and to rest) ...
JOIN_TRIES = 4        # ... or twice, four or eight times that where the shorter join would leave the path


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


def _duration(b: np.ndarray, steps: np.ndarray) -> float:
    root = np.sqrt(np.maximum(b, 0.0))
    return float(np.sum(2.0 * steps / np.maximum(root[1:] + root[:-1], 1e-12)))


def _grid(path: SmoothPath, limits: AxisLimits, lim: np.ndarray) -> np.ndarray:
    """Grid points (n,) along the path, about ``TIME_STEP`` of motion apart at a rough estimate of the speed there
    (the slow, tight places get the fine steps their quickly changing curvature needs)."""
    x = np.linspace(0.0, path.length, max(int(np.ceil(path.length / PRE_STEP)), 4) + 1)
    p = path.at(x)
    V, A = limits.velocity[lim], limits.acceleration[lim]
    J = np.where(np.isfinite(limits.jerk[lim]), limits.jerk[lim], 1e9)
    with np.errstate(divide="ignore"):
        speed = np.minimum.reduce([
            np.where(np.abs(p.dq[:, lim]) > 1e-9, V / np.abs(p.dq[:, lim]), np.inf).min(axis=1),
            np.where(np.abs(p.ddq[:, lim]) > 1e-9, np.sqrt(A / np.abs(p.ddq[:, lim])), np.inf).min(axis=1),
            np.where(np.abs(p.dddq[:, lim]) > 1e-9, np.cbrt(J / np.abs(p.dddq[:, lim])), np.inf).min(axis=1),
            np.full(len(x), SDOT_CAP)])
    # near the ends it starts and stops at rest (the rest bound of ``SpeedProgram``), and it cannot be much faster
    # just before or after a slow place than braking at a share of the acceleration allows
    steep = np.maximum(np.abs(p.dq[:, lim]).max(axis=0), 1e-9)
    j_rest = REST_JERK * float(np.min(J / steep))
    speed = np.minimum(speed, np.sqrt(j_rest**2 / 4.0 * (6.0 * np.minimum(x, x[-1] - x) / j_rest) ** (4.0 / 3.0)))
    speed = _braked(speed, np.diff(x), GRID_BRAKE * float(np.min(A / steep)))
    density = 1.0 / np.clip(TIME_STEP * speed, MIN_STEP, MAX_STEP)   # grid points per metre
    count = np.r_[0.0, np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(x))]
    n = max(int(np.ceil(count[-1])), 4)
    return np.interp(np.linspace(0.0, count[-1], n + 1), count, x)


class SpeedProgram:
    """The linear programs of one path and its limits on one grid; ``solve`` maximises b under a cap."""

    def __init__(self, path: SmoothPath, limits: AxisLimits):
        lim = np.isfinite(limits.velocity) & np.isfinite(limits.acceleration)
        sigma = _grid(path, limits, lim)
        h = np.diff(sigma)
        p = path.at(sigma)
        q1, q2, q3 = p.dq[:, lim], p.ddq[:, lim], p.dddq[:, lim]
        V, A = limits.velocity[lim], limits.acceleration[lim]
        J = np.where(np.isfinite(limits.jerk[lim]), limits.jerk[lim], 1e9)
        n, axes = len(sigma), int(lim.sum())
        steep = np.maximum(np.abs(q1).max(axis=0), 1e-9)
        self.a_sigma, self.j_sigma = float(np.min(A / steep)), float(np.min(J / steep))
        with np.errstate(divide="ignore"):
            ub = np.where(np.abs(q1) > 1e-9, (V / np.abs(q1)) ** 2, np.inf).min(axis=1)
            by_jerk = np.where(np.abs(q3) > 1e-9, (J / np.abs(q3)) ** (2.0 / 3.0), np.inf).min(axis=1)
            by_turn = np.where(np.abs(q2) > 1e-9, A / np.abs(q2), np.inf).min(axis=1)  # q'' b alone within A
        # from rest with |sigma_dddot| <= j: sigma = j t^3 / 6, so b <= j^2 / 4 (6 sigma / j)^(4/3)
        j_rest = REST_JERK * self.j_sigma
        rest = j_rest**2 / 4.0 * (6.0 * np.minimum(sigma, path.length - sigma).clip(0.0) / j_rest) ** (4.0 / 3.0)
        ub = np.minimum(np.minimum(ub, rest), SDOT_CAP**2)
        ub[0] = ub[-1] = 0.0

        # acceleration at both ends of each interval, with that interval's sigma_ddot = (b_k+1 - b_k) / (2 h_k)
        k = np.arange(n - 1)
        rows, cols, vals = [], [], []
        for i in range(axes):
            for at in ENDS:
                r = (len(ENDS) * i + at) * (n - 1) + k
                kk = k + at
                rows += [r, r, r]
                cols += [kk, k + 1, k]
                vals += [q2[kk, i], q1[kk, i] / (2 * h), -q1[kk, i] / (2 * h)]
        n_acc = len(ENDS) * axes * (n - 1)
        # jerk at interior points: b' by central differences, b'' by second differences (uneven steps h0, h1)
        m = np.arange(1, n - 1)
        h0, h1 = h[:-1], h[1:]
        hs = h0 + h1
        for i in range(axes):
            r = n_acc + i * (n - 2) + (m - 1)
            rows += [r, r, r]
            cols += [m - 1, m, m + 1]
            vals += [-1.5 * q2[m, i] / hs + q1[m, i] / (h0 * hs),
                     q3[m, i] - q1[m, i] / hs * (1.0 / h0 + 1.0 / h1),
                     1.5 * q2[m, i] / hs + q1[m, i] / (h1 * hs)]
        shape = (n_acc + axes * (n - 2), n)
        self.M = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape)
        self.reach = abs(self.M)   # |M| @ cap: the most a row can reach with 0 <= b <= cap
        self.a_rows = np.repeat(A, len(ENDS) * (n - 1))
        self.J, self.axes = J, axes
        self.cost = -np.r_[h[0], h[:-1] + h[1:], h[-1]]   # b weighted by the path length it stands for
        self.sigma, self.h = sigma, h
        self.top = np.minimum(ub, 1.5 * by_jerk)           # the cap never rises above this
        self.first_cap = np.minimum(np.minimum(ub, by_jerk), by_turn)

    def solve(self, cap: np.ndarray) -> np.ndarray | None:
        """The largest b <= cap within the limits, the jerk limit taken at sqrt(cap) (so met for any b <= cap)."""
        n = len(self.sigma)
        j_rows = np.repeat(self.J, n - 2) / np.tile(np.sqrt(np.maximum(cap[1:-1], 1e-12)), self.axes)
        bound = np.r_[self.a_rows, j_rows]
        live = self.reach @ cap > bound   # rows no b in [0, cap] can break are left out (about 1 in 8)
        # HiGHS's presolve costs more than it saves on these banded programs (measured: ~25 % slower with it)
        res = milp(self.cost, bounds=Bounds(0.0, cap), options={"presolve": False}, constraints=[
            LinearConstraint(self.M[live], -bound[live], bound[live])])
        return None if res.x is None else np.clip(res.x, 0.0, cap)

    def profile(self, b: np.ndarray) -> Profile:
        return Profile(self.sigma, b, _duration(b, self.h), self.a_sigma, self.j_sigma)


def _braked(speed: np.ndarray, dx: np.ndarray, a: float) -> np.ndarray:
    """speed (n,) lowered so that it changes no faster along the path than accelerating at ``a`` allows."""
    out = speed.copy()
    for k in range(1, len(out)):
        out[k] = min(out[k], np.sqrt(out[k - 1] ** 2 + 2.0 * a * dx[k - 1]))
    for k in range(len(out) - 2, -1, -1):
        out[k] = min(out[k], np.sqrt(out[k + 1] ** 2 + 2.0 * a * dx[k]))
    return out


def speed_profile(program: SpeedProgram, iterations: int = ITERATIONS) -> Profile:
    """The quickest of ``iterations`` programs, each capped at CAP_GROWTH times the last solution."""
    cap, best, stalled = program.first_cap, None, None
    for _ in range(iterations):
        b = program.solve(cap)
        if b is not None:
            root = np.sqrt(b)
            # the programs maximise b, not 1 / sqrt(b): on a very tight path one may come back with b = 0 at two
            # neighbouring points inside it (the motion would stop there for ever); such a solution is no profile
            stop = np.flatnonzero(root[1:-2] + root[2:-1] < STALL_SPEED)
            if len(stop):
                stalled = float(program.sigma[stop[0] + 1])
            else:
                candidate = program.profile(b)
                if best is None or candidate.duration < best.duration:
                    best = candidate
            cap = np.minimum(program.top, CAP_GROWTH * b + 1e-5)
    if best is None:
        why = "every linear program failed" if stalled is None else f"the speed falls to 0 at {stalled:.3f} m"
        raise TimingError(f"path: no speed profile within the velocity, acceleration and jerk limits ({why})")
    return best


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


class _QuinticHermite:
    """The C2 piecewise quintic through knots t (n,) with values, first and second derivatives (each (n,))."""

    def __init__(self, t: np.ndarray, p: np.ndarray, v: np.ndarray, a: np.ndarray):
        self.t = t
        h = np.diff(t)
        p0, p1, v0, v1, a0, a1 = p[:-1], p[1:], v[:-1] * h, v[1:] * h, a[:-1] * h**2, a[1:] * h**2
        # coefficients of u^0..u^5 on u = (t - t_k) / h_k in [0, 1]
        self.c = np.stack([p0, v0, 0.5 * a0,
                           10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1,
                           -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1,
                           6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1], axis=1)
        self.h = h

    def __call__(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.h) - 1)
        u = (t - self.t[k]) / self.h[k]
        c = self.c[k]
        if derivative == 0:
            return ((((c[:, 5] * u + c[:, 4]) * u + c[:, 3]) * u + c[:, 2]) * u + c[:, 1]) * u + c[:, 0]
        d = (((5 * c[:, 5] * u + 4 * c[:, 4]) * u + 3 * c[:, 3]) * u + 2 * c[:, 2]) * u + c[:, 1]
        return d / self.h[k]


class Scaling:
    """sigma(t) of a profile: Ruckig from rest, Hermite pieces through the grid, Ruckig to rest."""

    def __init__(self, profile: Profile):
        s, b = profile.sigma, profile.b
        step = np.diff(s)
        root = np.sqrt(b)
        acc = 0.5 * CubicSpline(s, b)(s, 1)   # sigma_ddot = b' / 2, from a twice-differentiable b
        a_s, j_s = profile.a_sigma, profile.j_sigma
        error = None
        for reach in JOIN * 2.0 ** np.arange(JOIN_TRIES):   # longer joins where a short one would leave the path
            ia = min(max(int(np.searchsorted(s, reach)), 1), len(s) // 3)
            try:
                self.start = _join((0.0, 0.0, 0.0), (s[ia], root[ia], acc[ia]), float(root[:ia + 1].max()), a_s, j_s)
                break
            except TimingError as exc:
                error = exc
        else:
            raise error
        for reach in JOIN * 2.0 ** np.arange(JOIN_TRIES):
            ib = max(min(int(np.searchsorted(s, s[-1] - reach)), len(s) - 2), ia + 1)
            try:
                self.end = _join((s[ib], root[ib], acc[ib]), (s[-1], 0.0, 0.0), float(root[ib:].max()), a_s, j_s)
                break
            except TimingError as exc:
                error = exc
        else:
            raise error
        dt = 2.0 * step[ia:ib] / np.maximum(root[ia + 1:ib + 1] + root[ia:ib], 1e-12)
        self.t_mid = np.r_[0.0, np.cumsum(dt)] + self.start.duration
        self.mid = _QuinticHermite(self.t_mid, s[ia:ib + 1], root[ia:ib + 1], acc[ia:ib + 1])
        self.length = float(s[-1])
        self.duration = float(self.t_mid[-1] + self.end.duration)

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
