"""Path-following time scaling: one s(t) for the whole formation, from a 1-DoF Ruckig on the path parameter.

Both bases and the object follow q(s(t)) with the same s, so the formation stays synchronous and the timed motion
stays on the planner's verified path. With q' = dq/ds and q'' = d^2q/ds^2 the axis velocity and acceleration are

    dq/dt = q' s_dot,        d^2q/dt^2 = q'' s_dot^2 + q' s_ddot,

so |s_ddot| <= a_s = ALPHA A / max|q'| and s_dot <= sqrt((1 - ALPHA) A / |q''|) together keep every axis within A;
s_dot <= V / |q'| keeps it within V. A backward pass turns that pointwise speed bound into one the path parameter
can brake for; Ruckig then runs online along the path (200 Hz inside, 50 Hz out) with the bound ahead of it as its
velocity limit and the path's end (at rest) as its target. The 50 Hz output is checked with finite differences; if
any share of the velocity or acceleration limit is above ``usage`` the whole scaling is redone with proportionally
lower limits. Jerk is bounded on s only: the planner's chain is C1, so the axes' acceleration steps at its segment
junctions and the finite-difference jerk there is reported (``figures.usage.jerk``), not bounded.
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
from runtime.timing.path import ChainPath

ALPHA = 0.3          # share of the acceleration limit left to s_ddot (the rest bounds the curvature term)
BETA = 0.5           # share of the jerk limit left to the s_dddot term
BRAKE = 0.9          # the backward pass brakes at this share of a_s: Ruckig's jerk ramps need the rest
GRID = 40            # path points per chain segment for the speed bound
SUBSTEPS = 4         # Ruckig ticks per output tick
SDOT_CAP = 1e3       # [1/s] bound where the path stands still in every limited axis
MAX_ATTEMPTS = 6


class TimingFigures(NamedTuple):
    """Attributes:
        duration: time from the first to the last setpoint [s].
        deviation: the path's distance from the chords between setpoints (position [m], yaw [rad]).
        usage: largest share of the velocity, acceleration and jerk limits (finite differences at the output rate).
        compute_time: wall time of the timing [s].
        attempts: scalings tried (more than 1 when the first broke ``usage`` and was redone slower).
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


def _check_rate(rate: float, usage: float) -> None:
    if not np.isfinite(rate) or not 1.0 <= rate <= 1000.0:
        raise TimingError(f"rate: {rate:g} Hz is not allowed (must be within [1, 1000] Hz)")
    if not np.isfinite(usage) or not 0.0 < usage <= 1.0:
        raise TimingError(f"usage: {usage:g} is not allowed (must be within (0, 1])")


def _speed_bound(points, limits: AxisLimits) -> tuple[np.ndarray, float, float]:
    """(n,) bound on s_dot at the points (the lower of each neighbourhood: the bound between two grid points may dip
    below both), and the bounds a_s on |s_ddot| and j_s on |s_dddot|."""
    lim = np.isfinite(limits.velocity) & np.isfinite(limits.acceleration)
    dq, ddq = np.abs(points.dq[:, lim]), np.abs(points.ddq[:, lim])
    V, A = limits.velocity[lim], limits.acceleration[lim]
    J = np.where(np.isfinite(limits.jerk[lim]), limits.jerk[lim], 1e9)
    peak = np.maximum(dq.max(axis=0), 1e-12)
    a_s = float(np.min(ALPHA * A / peak))
    j_s = float(np.min(BETA * J / peak))
    with np.errstate(divide="ignore"):
        by_v = np.where(dq > 1e-12, V / dq, np.inf).min(axis=1)
        by_a = np.where(ddq > 1e-12, np.sqrt((1 - ALPHA) * A / ddq), np.inf).min(axis=1)
    bound = np.minimum(np.minimum(by_v, by_a), SDOT_CAP)
    return _neighbourhood_min(bound), a_s, j_s


def _neighbourhood_min(x: np.ndarray) -> np.ndarray:
    return np.minimum(x, np.minimum(np.r_[x[1:], x[-1]], np.r_[x[0], x[:-1]]))


def _brake_curve(s: np.ndarray, bound: np.ndarray, a_s: float) -> np.ndarray:
    """(n,) largest s_dot at each point from which every bound ahead can still be met when braking at BRAKE a_s."""
    out = bound.copy()
    ds = np.diff(s)
    for i in range(len(s) - 2, -1, -1):
        out[i] = min(out[i], np.sqrt(out[i + 1] ** 2 + 2.0 * BRAKE * a_s * ds[i]))
    return out


def _scale(path: ChainPath, limits: AxisLimits, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(s, s_dot) at the output rate, from rest at s = 0 to rest at s = S."""
    points = path.grid(GRID)
    bound, a_s, j_s = _speed_bound(points, limits)
    curve = _brake_curve(points.s, bound, a_s)
    dt = 1.0 / (rate * SUBSTEPS)
    otg = ruckig.Ruckig(1, dt)
    inp, out = ruckig.InputParameter(1), ruckig.OutputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [path.length], [0.0], [0.0]
    inp.max_acceleration, inp.max_jerk = [a_s], [j_s]
    look = a_s / j_s + 2.0 * dt * SUBSTEPS  # [s] how far ahead the bound matters: one jerk ramp and a tick
    s_out, v_out = [0.0], [0.0]
    tick, max_ticks = 0, int(1e7)
    while tick < max_ticks:
        s, v = inp.current_position[0], inp.current_velocity[0]
        i0 = max(int(np.searchsorted(points.s, s, side="right")) - 1, 0)
        i1 = int(np.searchsorted(points.s, s + max(v, 0.0) * look + 1e-9, side="right")) + 1
        inp.max_velocity = [max(float(curve[i0:i1].min()), 1e-9)]
        try:
            result = otg.update(inp, out)
        except ruckig.RuckigError as exc:
            raise TimingError(f"path: Ruckig failed at s = {s:.4f} of {path.length:.4f}: {exc}") from exc
        tick += 1
        if tick % SUBSTEPS == 0 or result == ruckig.Result.Finished:
            s_out.append(out.new_position[0])
            v_out.append(out.new_velocity[0])
        if result == ruckig.Result.Finished:
            break
        out.pass_to_input(inp)
    s_out_arr = np.clip(np.array(s_out), 0.0, path.length)
    v_out_arr = np.array(v_out)
    if tick % SUBSTEPS:  # the last tick fell between output ticks: hold the (resting) end on the next output tick
        s_out_arr[-1], v_out_arr[-1] = path.length, 0.0
    return s_out_arr, v_out_arr


def time_path(chain: Chain, limits: AxisLimits, rate: float = 50.0, usage: float = USAGE) -> TimedPath:
    """Time the planner's ``chain`` (control points (M, 4, D)) within ``usage`` of ``limits`` (D axes), at ``rate``."""
    t0 = time.perf_counter()
    _check_rate(rate, usage)
    path = ChainPath(chain)
    if limits.dofs != path.dofs:
        raise TimingError(f"limits: {limits.dofs} axes given for a path with {path.dofs} (q has {path.dofs} axes)")
    dt = 1.0 / rate
    factor = usage
    for attempt in range(1, MAX_ATTEMPTS + 1):
        s, v = _scale(path, limits.scaled(factor), rate)
        q = path.at(s).q
        used = limit_usage(q, dt, limits)
        worst = max(used.velocity, used.acceleration)
        if worst <= usage or attempt == MAX_ATTEMPTS:
            break
        factor *= 0.98 * usage / worst
    if worst > usage:
        raise TimingError(f"path: no scaling within {usage:.0%} of the limits after {MAX_ATTEMPTS} attempts "
                          f"(velocity {used.velocity:.2f}, acceleration {used.acceleration:.2f}, "
                          f"jerk {used.jerk:.2f} of the limits)")
    dq = path.at(s).dq * v[:, None]
    dq[[0, -1]] = 0.0
    times = np.arange(len(s)) * dt
    figures = TimingFigures(float(times[-1]), chord_deviation(path, s), used, time.perf_counter() - t0, attempt)
    return TimedPath(times, s, q, dq, figures)
