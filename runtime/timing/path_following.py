"""Path-following time scaling: one s(t) for the whole formation, jerk-limited on every limited axis.

Both bases and the object follow the same path parameter, so the formation stays synchronous. Three steps:

1. Smooth (``cograsp.runtime.timing.smoothing``): the planner's chain is only C1 (its curvature steps at every junction,
   which no finite speed can take with bounded jerk), so it is replaced by a quintic B-spline by arc length that
   stays within ``tolerance`` (default ``SMOOTHING_TOLERANCE``) of it (bases and object, same-parameter distance;
   the ends exact). ``cograsp.runtime.timing.verified.time_verified`` picks the tolerance by the planner's re-check.
2. Profile (``cograsp.runtime.timing.profile``): the fastest sigma_dot(sigma) within the velocity, acceleration and jerk
   limits of every axis (the exact per-axis constraints, |q'' sigma_dot^2 + q' sigma_ddot| <= A and its jerk
   counterpart, as linear programs), at ``PROFILE_SHARE`` of ``usage`` for the 50 Hz sampling to spend.
3. Sample: sigma(t) from the profile, with 1-DoF Ruckig trajectories from and to rest at the ends, at the output
   rate. The output is checked with finite differences at that rate, with the robots at rest before and after;
   where a share of a limit is above ``usage`` (the profile's grid does not see between its points) the motion
   is slowed down locally in time, smoothly over about a second, and sampled again.

The setpoints' deviation from the planner's path (chords between setpoints included) is measured on the result;
above the smoothing tolerance plus ``MAX_CHORD`` (or above ``MAX_YAW_DEVIATION``) the timing fails rather than
stream an unverified path.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from cograsp.runtime.errors import TimingError
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.timing.deviation import Deviation, setpoint_deviation
from cograsp.runtime.timing.limits import USAGE, AxisLimits, LimitUsage, limit_usage
from cograsp.runtime.timing.path import ArcPath, ChainPath
from cograsp.runtime.timing.profile import Scaling, SpeedProgram, speed_profile
from cograsp.runtime.timing.smoothing import Fit, SmoothPath

SMOOTHING_TOLERANCE = 1e-3    # [m] the smooth path's largest distance from the planner's (the re-check's tolerance)
SMOOTHING_YAW = 1e-3          # [rad]
MAX_CHORD = 0.5e-3            # [m] allowed on top of the smoothing for the chords between setpoints
MAX_YAW_DEVIATION = 1.5e-3    # [rad] setpoints and chords from the planner's path
PROFILE_SHARE = 0.97          # share of ``usage`` the profile plans with
MAX_ATTEMPTS = 12
YAW_RADIUS = 0.5     # [m] the object's yaw counts as an arc this far out in the arc length
REST_SAMPLES = 3     # resting setpoints assumed before and after the motion for the finite-difference check
WARP_STEP = 1e-3     # [s] resolution of the slow-down's time map
WARP_WIDTH = 0.4     # [s] a slow-down is full this far either side of a broken limit, and fades over as long again
WARP_MARGIN = 1.03   # a slow-down asks for this much more than the excess


class TimingFigures(NamedTuple):
    """Attributes:
        duration: time from the first to the last setpoint [s].
        deviation: the path's distance from the chords between setpoints (position [m], yaw [rad]).
        usage: largest share of the velocity, acceleration and jerk limits (finite differences at the output rate).
        compute_time: wall time of the timing [s].
        attempts: samplings tried (more than 1 when one broke ``usage`` and was slowed down there).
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


class _TimeWarp:
    """A slow-down of a scaling's time tau, by a factor w(tau) >= 1 that rises smoothly around the places where the
    sampled motion broke a limit: new time t(tau) = integral of w; velocity, acceleration and jerk there shrink by
    about w, w^2 and w^3 (and w changes over a second or so, so its own rate adds little)."""

    def __init__(self, duration: float):
        self.tau = np.linspace(0.0, duration, max(int(np.ceil(duration / WARP_STEP)), 2) + 1)
        self.w = np.ones(len(self.tau))

    def slow(self, tau_at: np.ndarray, factor: np.ndarray) -> None:
        """Slow down by ``factor`` (m,) around the original times ``tau_at`` (m,)."""
        need = np.ones(len(self.tau))
        k = np.clip(np.searchsorted(self.tau, tau_at), 0, len(self.tau) - 1)
        np.maximum.at(need, k, factor)
        width = max(int(round(WARP_WIDTH / (self.tau[1] - self.tau[0]))), 1)
        need = maximum_filter1d(need, 2 * width + 1)
        for _ in range(2):   # two box averages: w and its rate change continuously
            need = uniform_filter1d(need, width + 1, mode="nearest")
        self.w *= np.maximum(need, 1.0)

    def times(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(tau, w) at new times every dt, the last at the end (w scaled up a little so that it falls on a tick)."""
        t = np.r_[0.0, np.cumsum(0.5 * (self.w[1:] + self.w[:-1]) * np.diff(self.tau))]
        n = max(int(np.ceil(t[-1] / dt - 1e-9)), 1)
        scale = n * dt / t[-1]
        tau = np.interp(np.arange(n + 1) * dt, t * scale, self.tau)
        return tau, np.interp(tau, self.tau, self.w) * scale


def _needs(q: np.ndarray, dt: float, limits: AxisLimits, usage: float) -> np.ndarray:
    """(n,) slow-down factor each setpoint of q (n, D) needs for the finite differences it is part of to fit
    ``usage`` (velocity: the share; acceleration: its square root; jerk: its cube root), 1 where they fit."""
    pad = rest_padded(q)
    need = np.ones(len(pad))
    for r, bound in ((1, limits.velocity), (2, limits.acceleration), (3, limits.jerk)):
        finite = np.isfinite(bound)
        share = (np.abs(np.diff(pad[:, finite], n=r, axis=0)) / dt**r / (usage * bound[finite])).max(axis=1)
        f = np.maximum(share, 1.0) ** (1.0 / r)
        for o in range(r + 1):   # a difference of order r spans r + 1 setpoints
            need[o:o + len(f)] = np.maximum(need[o:o + len(f)], f)
    need = need[REST_SAMPLES:REST_SAMPLES + len(q)]
    return np.where(need > 1.0, need * WARP_MARGIN, 1.0)


def time_path(chain: Chain, limits: AxisLimits, rate: float = 50.0, usage: float = USAGE,
              tolerance: float = SMOOTHING_TOLERANCE, smoothing: str = "local") -> TimedPath:
    """Time the planner's ``chain`` (control points (M, 4, D)) within ``usage`` of ``limits`` (D axes), at ``rate``,
    on a smooth path within ``tolerance`` [m] of the chain (setpoints within ``tolerance + MAX_CHORD`` of it);
    ``smoothing`` is how the tolerance is spent (``cograsp.runtime.timing.smoothing.SMOOTHINGS``)."""
    t0 = time.perf_counter()
    _check_rate(rate, usage)
    if not np.isfinite(tolerance) or not 0.0 < tolerance <= 0.03:
        raise TimingError(f"tolerance: {tolerance:g} m is not allowed (must be within (0, 0.03] m, the bases' margin)")
    path = ChainPath(chain)
    if limits.dofs != path.dofs:
        raise TimingError(f"limits: {limits.dofs} axes given for a path with {path.dofs} (q has {path.dofs} axes)")
    arc = ArcPath(path, _weights(path.dofs))
    smooth = SmoothPath(arc, tolerance, SMOOTHING_YAW, smoothing)
    scaling = Scaling(speed_profile(SpeedProgram(smooth, limits.scaled(usage * PROFILE_SHARE))))
    dt = 1.0 / rate
    warp = _TimeWarp(scaling.duration)
    for attempt in range(1, MAX_ATTEMPTS + 1):
        tau, w = warp.times(dt)
        sigma, sigma_dot = scaling.at(tau)
        sigma_dot = sigma_dot / w
        q = smooth.at(sigma).q
        used = limit_usage(rest_padded(q), dt, limits)
        if max(used) <= usage or attempt == MAX_ATTEMPTS:
            break
        need = _needs(q, dt, limits, usage)
        bad = need > 1.0
        warp.slow(tau[bad], need[bad])
    if max(used) > usage:
        raise TimingError(f"path: no scaling within {usage:.0%} of the limits after {MAX_ATTEMPTS} attempts "
                          f"(velocity {used.velocity:.2f}, acceleration {used.acceleration:.2f}, "
                          f"jerk {used.jerk:.2f} of the limits)")
    q[0], q[-1] = path.at(0.0).q[0], path.at(path.length).q[0]
    s = arc.s_of(sigma)
    dq = smooth.at(sigma).dq * sigma_dot[:, None]
    dq[[0, -1]] = 0.0
    deviation = setpoint_deviation(arc, sigma, q)
    if deviation.position > tolerance + MAX_CHORD or deviation.yaw > MAX_YAW_DEVIATION:
        allowed = (tolerance + MAX_CHORD) * 1e3
        raise TimingError(f"path: the timed setpoints stray {deviation.position * 1e3:.2f} mm and "
                          f"{deviation.yaw:.2e} rad from the planner's path (allowed: {allowed:.2f} mm, "
                          f"{MAX_YAW_DEVIATION:.2e} rad)")
    times = np.arange(len(s)) * dt
    figures = TimingFigures(float(times[-1]), deviation, used, time.perf_counter() - t0, attempt, smooth.fit)
    return TimedPath(times, s, q, dq, figures)
