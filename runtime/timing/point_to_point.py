"""Point-to-point moves (approach, arm reach, stops) timed by Ruckig directly, all axes synchronised."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import ruckig

from cograsp.runtime.errors import TimingError
from cograsp.runtime.timing.limits import USAGE, AxisLimits, LimitUsage, limit_usage


class TimedMove(NamedTuple):
    """Attributes:
        times: (n,) [s] every 1 / rate from 0; q, dq: (n, D) positions and velocities.
        duration: [s]; usage: share of the limits used (finite differences); compute_time: [s].
    """

    times: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    duration: float
    usage: LimitUsage
    compute_time: float


def _vector(name: str, value, dofs: int) -> list[float]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape != (dofs,):
        raise TimingError(f"{name}: needs {dofs} values, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise TimingError(f"{name}: {arr.tolist()} has non-finite entries (every entry must be a finite number)")
    return arr.tolist()


def _sample(traj, dofs: int, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = int(np.ceil(traj.duration * rate - 1e-9)) + 1
    times = np.arange(n) / rate
    q, dq = np.zeros((n, dofs)), np.zeros((n, dofs))
    for k, t in enumerate(times):
        p, v, _ = traj.at_time(min(t, traj.duration))
        q[k], dq[k] = p, v
    return times, q, dq


def move(start, target, limits: AxisLimits, start_velocity=None, rate: float = 50.0,
         usage: float = USAGE) -> TimedMove:
    """From ``start`` (D,) (moving at ``start_velocity``, default rest) to rest at ``target`` (D,), within ``usage``
    of ``limits`` (finite on every axis)."""
    t0 = time.perf_counter()
    dofs = limits.dofs
    if not np.isfinite(np.concatenate(limits)).all():
        raise TimingError("limits: a point-to-point move needs finite velocity, acceleration and jerk on every axis")
    if not np.isfinite(rate) or not 1.0 <= rate <= 1000.0:
        raise TimingError(f"rate: {rate:g} Hz is not allowed (must be within [1, 1000] Hz)")
    inp = ruckig.InputParameter(dofs)
    inp.current_position = _vector("start", start, dofs)
    inp.current_velocity = _vector("start_velocity", np.zeros(dofs) if start_velocity is None else start_velocity,
                                   dofs)
    inp.current_acceleration = [0.0] * dofs
    inp.target_position = _vector("target", target, dofs)
    inp.target_velocity, inp.target_acceleration = [0.0] * dofs, [0.0] * dofs
    return _solve(inp, limits, usage, rate, "move", t0)


def stop(position, velocity, limits: AxisLimits, rate: float = 50.0, usage: float = USAGE) -> TimedMove:
    """The quickest jerk-limited stop from ``position`` (D,) moving at ``velocity`` (D,): velocity control to zero."""
    t0 = time.perf_counter()
    dofs = limits.dofs
    if not np.isfinite(np.concatenate(limits)).all():
        raise TimingError("limits: a stop needs finite velocity, acceleration and jerk on every axis")
    inp = ruckig.InputParameter(dofs)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.synchronization = ruckig.Synchronization.No
    inp.current_position = _vector("position", position, dofs)
    inp.current_velocity = _vector("velocity", velocity, dofs)
    inp.current_acceleration = [0.0] * dofs
    inp.target_velocity, inp.target_acceleration = [0.0] * dofs, [0.0] * dofs
    return _solve(inp, limits, usage, rate, "stop", t0)


def _solve(inp: ruckig.InputParameter, limits: AxisLimits, usage: float, rate: float, what: str,
           t0: float) -> TimedMove:
    """Ruckig's offline trajectory for ``inp`` within ``usage`` of ``limits``, sampled at ``rate`` [Hz]."""
    dofs = limits.dofs
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (a.tolist() for a in limits.scaled(usage))
    traj = ruckig.Trajectory(dofs)
    try:
        ruckig.Ruckig(dofs).calculate(inp, traj)
    except ruckig.RuckigError as exc:
        raise TimingError(f"{what}: Ruckig could not time it: {exc}") from exc
    times, q, dq = _sample(traj, dofs, rate)
    return TimedMove(times, q, dq, float(traj.duration), limit_usage(q, 1.0 / rate, limits),
                     time.perf_counter() - t0)
