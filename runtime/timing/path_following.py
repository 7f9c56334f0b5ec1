"""Path-following time scaling: one s(t) for the whole formation, from a 1-DoF Ruckig on the path parameter.

Both bases and the object follow q(s(t)) with the same s, so the formation stays synchronous and the timed motion
stays on the planner's verified path. The parameter is the path's (weighted) arc length sigma rather than the
planner's nominal time, so q'' is curvature only. With q' = dq/dsigma and q'' = d^2q/dsigma^2 the axis velocity
and acceleration are

    dq/dt = q' sigma_dot,        d^2q/dt^2 = q'' sigma_dot^2 + q' sigma_ddot,

so |sigma_ddot| <= ALPHA A / max|q'| and sigma_dot <= sqrt((1 - ALPHA) A / |q''|) together keep every axis within
A; sigma_dot <= V / |q'| keeps it within V. A backward pass turns that pointwise speed bound into one the path
parameter can brake for; Ruckig then runs online along the path (200 Hz inside, 50 Hz out) with the bound ahead of
it as its velocity limit and the path's end (at rest) as its target. The 50 Hz output is checked with finite
differences; where a share of the velocity or acceleration limit is above ``usage`` the bound is lowered around
those setpoints and the scaling redone. Jerk is bounded on sigma only: the planner's chain is C1, so the axes'
acceleration steps at its segment junctions and the finite-difference jerk there is reported
(``figures.usage.jerk``), not bounded.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import ruckig

from runtime.errors import TimingError
from runtime.planning.bezier import Chain
from runtime.timing.deviation import Deviation, chord_deviation
from runtime.timing.limits import USAGE, AxisLimits, LimitUsage, limit_usage
from runtime.timing.path import ArcPath, ChainPath

ALPHA = 0.3          # share of the acceleration limit left to s_ddot (the rest bounds the curvature term)
BETA = 0.5           # share of the jerk limit left to the s_dddot term
BRAKE = 0.9          # the backward pass brakes at this share of a_min: Ruckig's jerk ramps need the rest
GRID = 40            # path points per chain segment (evenly in arc length) for the speed bound
SUBSTEPS = 4         # Ruckig ticks per output tick
SDOT_CAP = 1e3       # [1/s] bound where the path stands still in every limited axis
MAX_ATTEMPTS = 12
YAW_RADIUS = 0.5     # [m] the object's yaw counts as an arc this far out in the arc length


class TimingFigures(NamedTuple):
    """Attributes:
        duration: time from the first to the last setpoint [s].
        deviation: the path's distance from the chords between setpoints (position [m], yaw [rad]).
        usage: largest share of the velocity, acceleration and jerk limits (finite differences at the output rate).
        compute_time: wall time of the timing [s].
        attempts: scalings tried (more than 1 when one broke ``usage`` somewhere and was redone slower there).
    """

    duration: float
    deviation: Deviation
    usage: LimitUsage
    compute_time: float
    attempts: int


class TimedPath(NamedTuple):
    """Setpoints at a fixed rate.

    Attributes:
        times: (n,) [s] from 0, every 1 / rate.
        s: (n,) path parameter (nominal chain time) at each setpoint.
        q: (n, D) positions; dq: (n, D) velocities [unit/s].
        figures: duration, deviation, limit usage.
    """

    times: np.ndarray
    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    figures: TimingFigures


def _weights(dofs: int) -> np.ndarray:
    """Arc-length weights of q's axes: metres count as they are, the object's yaw as an arc of YAW_RADIUS."""
    w = np.ones(dofs)
    if dofs == 7:
        w[6] = YAW_RADIUS
    return w


def _check_rate(rate: float, usage: float) -> None:
    if not np.isfinite(rate) or not 1.0 <= rate <= 1000.0:
        raise TimingError(f"rate: {rate:g} Hz is not allowed (must be within [1, 1000] Hz)")
    if not np.isfinite(usage) or not 0.0 < usage <= 1.0:
        raise TimingError(f"usage: {usage:g} is not allowed (must be within (0, 1])")


class SpeedBound(NamedTuple):
    """The path's limits on the path parameter at grid points.

    Attributes:
        bound: (n,) s_dot bound (velocity limits and the curvature share 1 - ALPHA of the acceleration limits).
        a_min: bound on |s_ddot| (the share ALPHA of the acceleration limits); j_s: bound on |s_dddot|.
    """

    bound: np.ndarray
    a_min: float
    j_s: float


def _speed_bound(points, still: np.ndarray, limits: AxisLimits) -> SpeedBound:
    """Bounds at the grid points; each the lower of its neighbourhood (between two grid points it may dip below
    both)."""
    lim = np.isfinite(limits.velocity) & np.isfinite(limits.acceleration)
    dq, ddq = np.abs(points.dq[:, lim]), np.abs(points.ddq[:, lim])
    dq[still], ddq[still] = 0.0, 0.0  # where the chain stands still its neighbours bound the speed
    V, A = limits.velocity[lim], limits.acceleration[lim]
    J = np.where(np.isfinite(limits.jerk[lim]), limits.jerk[lim], 1e9)
    peak = np.maximum(dq.max(axis=0), 1e-12)
    a_min = float(np.min(ALPHA * A / peak))
    j_s = float(np.min(BETA * J / peak))
    with np.errstate(divide="ignore"):
        by_v = np.where(dq > 1e-12, V / dq, np.inf).min(axis=1)
        by_a = np.where(ddq > 1e-12, np.sqrt((1 - ALPHA) * A / ddq), np.inf).min(axis=1)
    bound = np.minimum(np.minimum(by_v, by_a), SDOT_CAP)
    return SpeedBound(_neighbourhood_min(bound), a_min, j_s)


def _neighbourhood_min(x: np.ndarray) -> np.ndarray:
    return np.minimum(x, np.minimum(np.r_[x[1:], x[-1]], np.r_[x[0], x[:-1]]))


def _brake_curve(s: np.ndarray, sb: SpeedBound) -> np.ndarray:
    """(n,) largest s_dot at each point from which every bound ahead can still be met, braking at BRAKE a_min."""
    out = sb.bound.copy()
    ds = np.diff(s)
    for i in range(len(s) - 2, -1, -1):
        out[i] = min(out[i], np.sqrt(out[i + 1] ** 2 + 2.0 * BRAKE * sb.a_min * ds[i]))
    return out


def _scale(arc: ArcPath, sb: SpeedBound, sigma_grid: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(sigma, sigma_dot) at the output rate, from rest at sigma = 0 to rest at the path's end."""
    points = sigma_grid
    curve = _brake_curve(points, sb)
    dt = 1.0 / (rate * SUBSTEPS)
    otg = ruckig.Ruckig(1, dt)
    inp, out = ruckig.InputParameter(1), ruckig.OutputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [arc.length], [0.0], [0.0]
    # a constant s_ddot bound: Ruckig's jerk ramps cannot follow one that changes along the path (measured: a
    # bound by the curvature left at each point overshot tight turns and ended slower after the repairs)
    inp.max_acceleration, inp.max_jerk = [sb.a_min], [sb.j_s]
    look = 2.0 * sb.a_min / sb.j_s + 2.0 * dt * SUBSTEPS  # [s] time to turn full acceleration into braking, a tick
    s_out, v_out = [0.0], [0.0]
    tick, max_ticks = 0, int(1e7)
    while tick < max_ticks:
        s, v = inp.current_position[0], inp.current_velocity[0]
        i0 = max(int(np.searchsorted(points, s, side="right")) - 1, 0)
        i1 = int(np.searchsorted(points, s + max(v, 0.0) * look + 1e-9, side="right")) + 1
        cap = max(float(curve[i0:i1].min()), 1e-9)
        inp.max_velocity = [cap]
        try:
            result = otg.update(inp, out)
        except ruckig.RuckigError as exc:
            raise TimingError(f"path: Ruckig failed at {s:.4f} of {arc.length:.4f} along the path: {exc}") from exc
        tick += 1
        if tick % SUBSTEPS == 0 or result == ruckig.Result.Finished:
            s_out.append(out.new_position[0])
            v_out.append(out.new_velocity[0])
        if result == ruckig.Result.Finished:
            break
        out.pass_to_input(inp)
    s_out_arr = np.clip(np.array(s_out), 0.0, arc.length)
    v_out_arr = np.array(v_out)
    if tick % SUBSTEPS:  # the last tick fell between output ticks: hold the (resting) end on the next output tick
        s_out_arr[-1], v_out_arr[-1] = arc.length, 0.0
    return s_out_arr, v_out_arr


def _repair(bound: np.ndarray, grid: np.ndarray, sigma: np.ndarray, v: np.ndarray, q: np.ndarray, dt: float,
            limits: AxisLimits, usage: float) -> np.ndarray:
    """The speed bound lowered around the setpoints whose finite differences broke ``usage`` (from the second
    before them, where the braking for them began, to just after), by the square root of the excess (the
    acceleration grows with the square of the speed)."""
    lim = np.isfinite(limits.velocity) & np.isfinite(limits.acceleration)
    over = np.zeros(len(q))
    vel = (np.abs(np.diff(q[:, lim], axis=0)) / dt / limits.velocity[lim]).max(axis=1) / usage
    acc = (np.abs(np.diff(q[:, lim], n=2, axis=0)) / dt**2 / limits.acceleration[lim]).max(axis=1) / usage
    over[1:] = np.maximum(over[1:], vel)
    over[1:-1] = np.maximum(over[1:-1], np.sqrt(acc))
    out = bound.copy()
    back = int(round(1.0 / dt))
    for k in np.flatnonzero(over > 1.0):
        lo, hi = sigma[max(k - back, 0)], sigma[min(k + 2, len(sigma) - 1)]
        sel = (grid >= lo) & (grid <= hi)
        out[sel] = np.minimum(out[sel], 0.95 * v[k] / over[k])
    return out


def time_path(chain: Chain, limits: AxisLimits, rate: float = 50.0, usage: float = USAGE) -> TimedPath:
    """Time the planner's ``chain`` (control points (M, 4, D)) within ``usage`` of ``limits`` (D axes), at ``rate``."""
    t0 = time.perf_counter()
    _check_rate(rate, usage)
    path = ChainPath(chain)
    arc = ArcPath(path, _weights(path.dofs))
    if limits.dofs != path.dofs:
        raise TimingError(f"limits: {limits.dofs} axes given for a path with {path.dofs} (q has {path.dofs} axes)")
    dt = 1.0 / rate
    grid = np.linspace(0.0, arc.length, len(path.C) * GRID + 1)
    points, still = arc.at(grid)
    sb = _speed_bound(points, still, limits.scaled(usage))
    for attempt in range(1, MAX_ATTEMPTS + 1):
        sigma, v = _scale(arc, sb, grid, rate)
        s = arc.s_of(sigma)
        q = path.at(s).q
        used = limit_usage(q, dt, limits)
        worst = max(used.velocity, used.acceleration)
        if worst <= usage or attempt == MAX_ATTEMPTS:
            break
        sb = sb._replace(bound=_repair(sb.bound, grid, sigma, v, q, dt, limits, usage))
    if worst > usage:
        raise TimingError(f"path: no scaling within {usage:.0%} of the limits after {MAX_ATTEMPTS} attempts "
                          f"(velocity {used.velocity:.2f}, acceleration {used.acceleration:.2f}, "
                          f"jerk {used.jerk:.2f} of the limits)")
    tangent, still = arc.at(sigma)
    dq = np.where(still[:, None], 0.0, np.nan_to_num(tangent.dq) * v[:, None])
    dq[[0, -1]] = 0.0
    times = np.arange(len(s)) * dt
    figures = TimingFigures(float(times[-1]), chord_deviation(path, s), used, time.perf_counter() - t0, attempt)
    return TimedPath(times, s, q, dq, figures)
