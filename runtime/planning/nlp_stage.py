"""The planner's NLP stage (paper App. B): attempts in order, each solution re-checked, the first verified one wins.

``solve_stage(situation, problem, ...)`` is the one attempt loop: the planner runs it on the input its region
chain builds, and the NLP benchmark (bench/nlp.py) on saved inputs. An attempt is (solver, straightened warm
start); with ``NlpOptions.stop_when_hopeless`` a failed attempt that is ``NlpResult.hopeless`` (the solver's
infeasibility exit or its iteration limit) ends the stage.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from cograsp.runtime.planning.arm_check import ArmCheck
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.nlp import NlpOptions, NlpResult, SegmentRegions, solve_chain
from cograsp.runtime.planning.recheck import RecheckResult, recheck

log = logging.getLogger(__name__)

#: the NLP attempts in order: (solver, straightened warm start); ``PlannerOptions.attempts`` takes the first ones
ATTEMPTS = (("snopt", False), ("snopt", True), ("ipopt", False))


class NlpProblem(NamedTuple):
    """The NLP's input for one pair.

    Attributes:
        formation: the pair's formation.
        segments: regions of each of the M segments.
        warm: (M, 4, 7) warm-start control points along the corridor.
        goal_xy: (2,) object goal position, world frame [m].
        goal_yaw: object goal yaw, world frame [rad], or None when free.
        seconds: time the planner spent building it (prefilter to segments) [s].
    """

    formation: PairFormation
    segments: list[SegmentRegions]
    warm: np.ndarray
    goal_xy: tuple[float, float]
    goal_yaw: float | None
    seconds: float = 0.0


class StageResult(NamedTuple):
    """Attributes:
        verdict: "feasible", or the planner's reason for this stage: "recheck_failed", "nlp_infeasible",
            "time_limit" (the deadline came before an attempt).
        detail: a sentence for people (the planner's ``PlanResult.detail``).
        chain: the re-checked chain, or None.
        attempts: NLP attempts made.
        nlp_seconds, recheck_seconds: time in the solver calls and in the re-checks [s].
        statuses: each attempt's solver, warm start and status.
        check: the last re-check, or None.
    """

    verdict: str
    detail: str
    chain: Chain | None
    attempts: int
    nlp_seconds: float
    recheck_seconds: float
    statuses: list[str]
    check: RecheckResult | None


def straightened(warm: np.ndarray) -> np.ndarray:
    """The second warm start: the same segment end points with zero tangents (slower, rounder turns)."""
    out = warm.copy()
    out[:, 1] = out[:, 0]
    out[:, 2] = out[:, 3]
    return out


def solve_stage(situation, problem: NlpProblem, options: NlpOptions = NlpOptions(),
                attempts: tuple[tuple[str, bool], ...] = ATTEMPTS, recheck_samples: int = 50,
                arm: ArmCheck | None = None, deadline: float = math.inf,
                solve: Callable[..., NlpResult] = solve_chain) -> StageResult:
    """The NLP stage on one problem: ``attempts`` in order, each solution re-checked (with the arm check ``arm``
    when given), the first verified one returned. No attempt starts after ``deadline`` (a ``time.perf_counter()``
    value). ``solve`` has the signature of :func:`cograsp.runtime.planning.nlp.solve_chain` (the benchmark passes the
    first formulation)."""
    nlp_s = check_s = 0.0
    statuses: list[str] = []
    last_check = None
    made = 0
    f = problem.formation
    warm = np.asarray(problem.warm, dtype=float)
    for solver, straight in attempts:
        if time.perf_counter() > deadline:
            return StageResult("time_limit", f"stopped after {made} attempts", None, made, nlp_s, check_s, statuses,
                               last_check)
        made += 1
        guess = straightened(warm) if straight else warm
        res = solve(f, problem.segments, guess, problem.goal_xy, problem.goal_yaw, options._replace(solver=solver))
        nlp_s += res.seconds
        statuses.append(f"{solver}{'/straightened' if straight else ''}: {res.status}")
        if not res.success:
            log.debug("pair (%d, %d) attempt %d (%s): %s", f.i, f.j, made, solver, res.status)
            if options.stop_when_hopeless and res.hopeless:
                break  # SNOPT went elastic or spent its budget: no later attempt verified such a pair
            continue
        t = time.perf_counter()
        last_check = recheck(situation, f, res.chain, recheck_samples, arm=arm)
        check_s += time.perf_counter() - t
        if last_check.ok:
            return StageResult("feasible", f"{res.solver}: {res.status}, {res.chain.segments} segments", res.chain,
                               made, nlp_s, check_s, statuses, last_check)
        statuses[-1] += " (re-check failed)"
        log.debug("pair (%d, %d) attempt %d failed the re-check: %s", f.i, f.j, made, last_check.first)
    if last_check is not None:
        v = last_check.first
        return StageResult("recheck_failed", f"{v.kind} at t={v.time:.2f} s by {v.amount:.4f}: {v.detail}", None,
                           made, nlp_s, check_s, statuses, last_check)
    return StageResult("nlp_infeasible", f"{made} attempts", None, made, nlp_s, check_s, statuses, None)
