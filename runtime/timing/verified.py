"""The timed transport path re-checked as the planner checks its own: nothing streams without passing it.

``time_path`` smooths the planner's chain within a tolerance. How close is close enough depends on the scene (the
bases keep a 30 mm margin from obstacles, the object none beyond the re-check's 1 mm tolerance), so instead of
trusting a fixed bound this times the path at the loosest of ``TOLERANCES`` first (the quickest) and runs the
planner's dense re-check (``cograsp.runtime.planning.recheck``: collisions, map, reach band, formation radius, yaw
window, start, goal, rest) on the setpoints themselves, joined by the C1 cubic through their positions and velocities
(through every ``EVERY``-th of them where that stays within ``CHAIN_FIT`` of all).
If it fails, the next, tighter tolerance is tried; if every one fails, TimingError names the violations.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import TimingError
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.recheck import RecheckResult, recheck
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.timing.limits import USAGE, AxisLimits
from cograsp.runtime.timing.path_following import TimedPath, _check_rate, time_path

TOLERANCES = (2e-3, 1e-3, 0.5e-3)   # [m] smoothing tolerances tried, loosest (quickest) first
EVERY = 10           # setpoint intervals per segment of the chain the re-check samples (50 samples a segment) ...
CHAIN_FIT = 1e-4     # [m] ... as long as that chain passes this close to every setpoint


class VerifiedTiming(NamedTuple):
    """Attributes:
        timed: the setpoints that passed.
        recheck: the re-check they passed.
        tolerance: [m] the smoothing tolerance they were timed at.
        tried: tolerances tried (1 when the first passed).
        recheck_time: [s] wall time of the re-checks.
    """

    timed: TimedPath
    recheck: RecheckResult
    tolerance: float
    tried: int
    recheck_time: float


def setpoint_chain(timed: TimedPath, every: int = 1) -> Chain:
    """The C1 cubic chain through every ``every``-th setpoint's position and velocity (segments of ``every``
    setpoint intervals; the last setpoint repeated at rest until the count fits): what the re-check samples."""
    q, dq = timed.q, timed.dq
    extra = (-(len(q) - 1)) % every
    q = np.vstack([q, np.repeat(q[-1:], extra, axis=0)])
    dq = np.vstack([dq, np.zeros((extra, dq.shape[1]))])
    q, dq = q[::every], dq[::every]
    h = float(timed.times[1] - timed.times[0]) * every
    return Chain(np.stack([q[:-1], q[:-1] + h * dq[:-1] / 3.0, q[1:] - h * dq[1:] / 3.0, q[1:]], axis=1), h)


def _checked_chain(timed: TimedPath) -> Chain:
    """The coarsest setpoint chain (``EVERY`` setpoints a segment, or fewer) that passes within ``CHAIN_FIT`` of
    every setpoint: the re-check then samples the setpoints' own path, at a tenth of the cost of one segment per
    setpoint."""
    every = EVERY
    while True:
        chain = setpoint_chain(timed, every)
        gap = chain.at(timed.times) - timed.q
        if every == 1 or max(np.hypot(gap[:, a], gap[:, b]).max() for a, b in ((0, 1), (2, 3), (4, 5))) <= CHAIN_FIT:
            return chain
        every = max(every // 2, 1)


def time_verified(situation: Situation, formation: PairFormation, chain: Chain, limits: AxisLimits,
                  rate: float = 50.0, usage: float = USAGE, tolerances=TOLERANCES,
                  smoothing: str = "local") -> VerifiedTiming:
    """Time the planner's ``chain`` for ``formation`` in ``situation`` (see ``time_path``) at the loosest smoothing
    tolerance whose setpoints pass the planner's re-check."""
    if len(tolerances) == 0:
        raise TimingError("tolerances: none given (needs at least one smoothing tolerance [m])")
    _check_rate(rate, usage)   # bad input fails at once, not once per tolerance
    failures = []
    spent = 0.0
    for tried, tolerance in enumerate(tolerances, start=1):
        try:
            timed = time_path(chain, limits, rate=rate, usage=usage, tolerance=tolerance, smoothing=smoothing)
        except TimingError as exc:   # e.g. no smooth path that close, or no profile on it: try the next one
            failures.append(f"{tolerance * 1e3:.2f} mm: {exc}")
            continue
        if len(timed.times) < 2:
            raise TimingError("path: the timed path has fewer than 2 setpoints")
        t0 = time.perf_counter()
        check = recheck(situation, formation, _checked_chain(timed))
        spent += time.perf_counter() - t0
        if check.ok:
            return VerifiedTiming(timed, check, float(tolerance), tried, spent)
        first = check.first
        failures.append(f"{tolerance * 1e3:.2f} mm: {first.kind} by {first.amount * 1e3:.2f} mm at {first.time:.2f} s")
    raise TimingError("path: no timing passed the planner's re-check (" + "; ".join(failures) + ")")
