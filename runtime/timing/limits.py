"""Per-axis velocity, acceleration and jerk limits for timing, and their checks.

The Dingo-O publishes velocity and acceleration limits (robots config) but no jerk limit, and the robots config
reader accepts no jerk field: ``DEFAULT_BASE_JERK`` is the documented default.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.config.robots import RobotsConfig
from cograsp.runtime.errors import TimingError

DEFAULT_BASE_JERK = 5.0   # [m/s^3] per axis; 5x the acceleration limit: reaches 1.0 m/s^2 in 0.2 s (10 ticks)
USAGE = 0.9               # share of each limit the timed output may use
BASE_AXES = (0, 1, 2, 3)  # x_r1, y_r1, x_r2, y_r2 of q = (x_r1, y_r1, x_r2, y_r2, x_o, y_o, yaw_o)


class AxisLimits(NamedTuple):
    """Per-axis limits, each (D,); ``inf`` leaves an axis unlimited (the object rides on the bases).

    Attributes:
        velocity: [unit/s].
        acceleration: [unit/s^2].
        jerk: [unit/s^3].
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @property
    def dofs(self) -> int:
        return len(self.velocity)

    def scaled(self, factor: float) -> AxisLimits:
        return AxisLimits(self.velocity * factor, self.acceleration * factor, self.jerk * factor)


def axis_limits(velocity, acceleration, jerk, dofs: int | None = None, allow_unlimited: bool = True) -> AxisLimits:
    """Checked limits. Scalars are broadcast to ``dofs`` axes. Raises TimingError naming the bad entry."""
    out = []
    for name, value in (("max_velocity", velocity), ("max_acceleration", acceleration), ("max_jerk", jerk)):
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if dofs is not None and arr.size == 1:
            arr = np.full(dofs, float(arr[0]))
        if arr.ndim != 1 or (dofs is not None and len(arr) != dofs):
            raise TimingError(f"{name}: needs {dofs} values (one per axis), got shape {arr.shape}")
        for k, v in enumerate(arr):
            allowed = "> 0, or inf for an unlimited axis" if allow_unlimited else "finite and > 0"
            if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_unlimited):
                raise TimingError(f"{name}[{k}]: {v:g} is not allowed (must be {allowed})")
        out.append(arr)
    lim = AxisLimits(*out)
    if len({len(a) for a in lim}) != 1:
        raise TimingError(f"limits: velocity, acceleration and jerk need the same number of axes, got "
                          f"{len(lim.velocity)}, {len(lim.acceleration)}, {len(lim.jerk)}")
    if not np.isfinite(lim.velocity).any() or not np.isfinite(lim.acceleration).any():
        raise TimingError("limits: at least one axis needs finite velocity and acceleration limits")
    return lim


def formation_limits(robots: RobotsConfig, jerk: float = DEFAULT_BASE_JERK) -> AxisLimits:
    """Limits on the planner's q (7,): both bases' x and y from the robots config, the object's axes unlimited."""
    v = np.full(7, math.inf)
    a = np.full(7, math.inf)
    j = np.full(7, math.inf)
    v[list(BASE_AXES)] = robots.base.max_speed
    a[list(BASE_AXES)] = robots.base.max_accel
    j[list(BASE_AXES)] = jerk
    return axis_limits(v, a, j, 7)


def base_limits(robots: RobotsConfig, jerk: float = DEFAULT_BASE_JERK) -> AxisLimits:
    """Limits on one base's (x, y) for point-to-point moves (approach, stops)."""
    return axis_limits(robots.base.max_speed, robots.base.max_accel, jerk, 2, allow_unlimited=False)


class LimitUsage(NamedTuple):
    """Largest share of each limit used by a sampled motion, from finite differences of its positions.

    Attributes:
        velocity, acceleration, jerk: max over limited axes and samples of |d^r q| / limit (1.0 = at the limit).
    """

    velocity: float
    acceleration: float
    jerk: float


def limit_usage(q: np.ndarray, dt: float, limits: AxisLimits) -> LimitUsage:
    """Usage of ``limits`` by positions q (n, D) sampled every dt [s] (first, second, third differences)."""
    shares = []
    for r, bound in ((1, limits.velocity), (2, limits.acceleration), (3, limits.jerk)):
        if len(q) <= r:
            shares.append(0.0)
            continue
        d = np.abs(np.diff(q, n=r, axis=0)) / dt**r
        finite = np.isfinite(bound)
        shares.append(float((d[:, finite] / bound[finite]).max()) if finite.any() else 0.0)
    return LimitUsage(*shares)
