"""Path-following time scaling: one s(t) for the whole formation, jerk-limited on every limited axis.

Both bases and the object follow the same path parameter, so the formation stays synchronous. Three steps:

1. Smooth (``runtime.timing.smoothing``): the planner's chain is only C1 (its curvature steps at every junction,
   which no finite speed can take with bounded jerk), so it is replaced by a quintic B-spline by arc length that
   stays within ``SMOOTHING_TOLERANCE`` of it (bases and object, same-parameter distance; the ends exact).
2. Profile (``runtime.timing.profile``): the fastest sigma_dot(sigma) within the velocity, acceleration and jerk
   limits of every axis (the exact per-axis constraints, |q'' sigma_dot^2 + q' sigma_ddot| <= A and its jerk
   counterpart, as linear programs), at ``PROFILE_SHARE`` of ``usage`` for the 50 Hz sampling to spend.
3. Sample: sigma(t) from the profile, with 1-DoF Ruckig trajectories from and to rest at the ends, at the output
   rate. The output is checked with finite differences at that rate, with the robots at rest before and after;
   where a share of a limit is above ``usage`` the whole motion is slowed uniformly (velocity, acceleration and
   jerk scale with the first, second and third power of the slow-down) and sampled again.

The setpoints' deviation from the planner's path (chords between setpoints included) is measured on the result;
above the smoothing tolerance plus ``MAX_CHORD`` (or above ``MAX_YAW_DEVIATION``) the timing fails rather than
stream an unverified path.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from runtime.errors import TimingError
from runtime.planning.bezier import Chain
from runtime.timing.deviation import Deviation, chord_deviation
from runtime.timing.limits import USAGE, AxisLimits, LimitUsage, limit_usage
from runtime.timing.path import ArcPath, ChainPath
from runtime.timing.profile import Scaling, SpeedProgram, speed_profile
from runtime.timing.smoothing import Fit, SmoothPath

SMOOTHING_TOLERANCE = 1e-3    # [m] the smooth path's largest distance from the planner's (the re-check's tolerance)
SMOOTHING_YAW = 1e-3          # [rad]
MAX_CHORD = 0.5e-3            # [m] allowed on top of the smoothing for the chords between setpoints
MAX_YAW_DEVIATION = 1.5e-3    # [rad] setpoints and chords from the planner's path
PROFILE_SHARE = 0.97          # share of ``usage`` the profile plans with
MAX_ATTEMPTS = 6
YAW_RADIUS = 0.5     # [m] the object's yaw counts as an arc this far out in the arc length
REST_SAMPLES = 3     # resting setpoints assumed before and after the motion for the finite-difference check


class TimingFigures(NamedTuple):
    """Attributes:
        duration: time from the first to the last setpoint [s].
        deviation: the path's distance from the chords between setpoints (position [m], yaw [rad]).
        usage: largest share of the velocity, acceleration and jerk limits (finite differences at the output rate).
        compute_time: wall time of the timing [s].
        attempts: samplings tried (more than 1 when one broke ``usage`` and was redone uniformly slower).
        smoothing: how far the smooth path strays from the planner's (position, yaw, formation bend).
    """

    duration: float
    deviation: Deviation
    usage: LimitUsage
    compute_time: float
    attempts: int
    smoothing: Fit


class TimedPath(NamedTuple):
    """Setpoints at a fixed rate.

    Attributes:
        times: (n,) [s] from 0, every 1 / rate.
        s: (n,) the planner's path parameter (nominal chain time) each setpoint follows.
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


def rest_padded(q: np.ndarray) -> np.ndarray:
    """q (n, D) with ``REST_SAMPLES`` copies of its first and last rows: the robots rest before and after."""
    return np.vstack([np.repeat(q[:1], REST_SAMPLES, axis=0), q, np.repeat(q[-1:], REST_SAMPLES, axis=0)])


def _slow_down(used: LimitUsage, usage: float) -> float:
    """Time stretch (<= 1) that brings each finite-difference share within ``usage``, with a little to spare."""
    f = min(1.0, usage / max(used.velocity, 1e-12), np.sqrt(usage / max(used.acceleration, 1e-12)),
            np.cbrt(usage / max(used.jerk, 1e-12)))
    return 0.995 * f if f < 1.0 else 1.0


def time_path(chain: Chain, limits: AxisLimits, rate: float = 50.0, usage: float = USAGE,
              tolerance: float = SMOOTHING_TOLERANCE) -> TimedPath:
    """Time the planner's ``chain`` (control points (M, 4, D)) within ``usage`` of ``limits`` (D axes), at ``rate``,
    on a smooth path within ``tolerance`` [m] of the chain (setpoints within ``tolerance + MAX_CHORD`` of it)."""
    t0 = time.perf_counter()
    _check_rate(rate, usage)
    if not np.isfinite(tolerance) or not 0.0 < tolerance <= 0.03:
        raise TimingError(f"tolerance: {tolerance:g} m is not allowed (must be within (0, 0.03] m, the bases' margin)")
    path = ChainPath(chain)
    if limits.dofs != path.dofs:
        raise TimingError(f"limits: {limits.dofs} axes given for a path with {path.dofs} (q has {path.dofs} axes)")
    arc = ArcPath(path, _weights(path.dofs))
    smooth = SmoothPath(arc, tolerance, SMOOTHING_YAW)
    scaling = Scaling(speed_profile(SpeedProgram(smooth, limits.scaled(usage * PROFILE_SHARE))))
    dt = 1.0 / rate
    stretch = 1.0
    for attempt in range(1, MAX_ATTEMPTS + 1):
        n = int(np.ceil(scaling.duration / (stretch * dt) - 1e-9))
        stretch = scaling.duration / (n * dt)  # the last setpoint falls on the path's end
        sigma, sigma_dot = scaling.at(np.arange(n + 1) * dt * stretch)
        q = smooth.at(sigma).q
        used = limit_usage(rest_padded(q), dt, limits)
        if max(used) <= usage or attempt == MAX_ATTEMPTS:
            break
        stretch *= _slow_down(used, usage)
    if max(used) > usage:
        raise TimingError(f"path: no scaling within {usage:.0%} of the limits after {MAX_ATTEMPTS} attempts "
                          f"(velocity {used.velocity:.2f}, acceleration {used.acceleration:.2f}, "
                          f"jerk {used.jerk:.2f} of the limits)")
    q[0], q[-1] = path.at(0.0).q[0], path.at(path.length).q[0]
    s = arc.s_of(sigma)
    dq = smooth.at(sigma).dq * (sigma_dot * stretch)[:, None]
    dq[[0, -1]] = 0.0
    deviation = chord_deviation(path, s, q)
    if deviation.position > tolerance + MAX_CHORD or deviation.yaw > MAX_YAW_DEVIATION:
        allowed = (tolerance + MAX_CHORD) * 1e3
        raise TimingError(f"path: the timed setpoints stray {deviation.position * 1e3:.2f} mm and "
                          f"{deviation.yaw:.2e} rad from the planner's path (allowed: {allowed:.2f} mm, "
                          f"{MAX_YAW_DEVIATION:.2e} rad)")
    times = np.arange(len(s)) * dt
    figures = TimingFigures(float(times[-1]), deviation, used, time.perf_counter() - t0, attempt, smooth.fit)
    return TimedPath(times, s, q, dq, figures)
