"""The decision: rank the pairs of a situation, verify them with the planner in order until one is feasible."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.scene.situation import Situation

log = logging.getLogger(__name__)

ORDERS = ("ranked", "random")
UNTIMED = "untimed"   # the verdict on a feasible pair its ``accept`` turned down (no timing stays in its corridor)


class Decision(NamedTuple):
    """Attributes:
        result: the first feasible PlanResult its ``accept`` took, or None.
        rank: its place in the order (1 = first), or 0.
        tried: one dict per pair looked at (rank, pair, verdict, seconds; ``accept_s`` and, where turned down,
            ``why`` for the feasible ones).
        ranking_s: ranking time [s] (0 for the random order); planning_s: planner time [s], without ``accept``.
        pairs: the order used, (k, 2).
    """

    result: Any
    rank: int
    tried: list[dict]
    ranking_s: float
    planning_s: float
    pairs: np.ndarray

    @property
    def planner_calls(self) -> int:
        return sum(1 for t in self.tried if t["verdict"] != "start")

    @property
    def accept_s(self) -> float:
        """Seconds ``accept`` took over every feasible pair (for the mission: timing them)."""
        return accept_seconds(self.tried)

    @property
    def planned(self) -> int:
        """Pairs the planner searched past its start checks and prefilters (what ``k`` bounds)."""
        return planned_count(self.tried)


def is_search(verdict: str) -> bool:
    """A verdict the planner reached past its start checks and sound prefilters (what ``k`` bounds)."""
    from cograsp.runtime.planning.planner import PROOF_REASONS

    return verdict != "start" and verdict not in PROOF_REASONS


def planned_count(tried: list[dict]) -> int:
    """Distinct pairs searched (a pair the fast judge left to the full planner has two entries, one rank)."""
    return len({t["rank"] for t in tried if is_search(t["verdict"])})


def accept_seconds(tried: list[dict]) -> float:
    return sum(t.get("accept_s", 0.0) for t in tried)


def pair_order(situation: Situation, candidates: GraspCandidates, k: int, order: str = "ranked", ranker=None,
               seed: int = 0, per_grasp_pair: int | None = None) -> tuple[np.ndarray, float]:
    """(the first k pairs (k, 2) of ``order`` that pass the planner's start checks, seconds spent ordering).
    ``ranked`` needs an OnnxGraspRanker; ``random`` is the uniform order of the unordered pairs (the baseline).
    Pairs the start checks reject (both robots on one grasp point, bases overlapping or closer than the
    separation bound: exact and instant) are passed over in either order, so that k counts planner calls.
    ``per_grasp_pair``: at most this many pairs on the same two grasp points before every other two have had
    their turn (the rest keep their order behind; ``cograsp.runtime.ranking.diverse``): the CE model's top pairs
    crowd on a few grasp points (7-11 of 105 in the first 400 on novel triangles), and where one of them cannot
    pass, its neighbours mostly cannot either."""
    from cograsp.runtime.mission.errors import MissionError
    from cograsp.runtime.planning.formation import start_ok
    from cograsp.runtime.ranking.diverse import diverse_order

    if order not in ORDERS:
        raise MissionError(f"order: {order!r} is not allowed (allowed: {', '.join(ORDERS)})")
    t = time.perf_counter()
    iu, ju = np.triu_indices(candidates.m, 1)
    if order == "ranked":
        from cograsp.runtime.ranking.sample import sample_from_situation

        if ranker is None:
            raise MissionError("order 'ranked' needs a ranker")
        pairs = ranker.rank(sample_from_situation(situation, candidates), len(iu)).pairs
    else:
        rng = np.random.default_rng(seed)
        pick = rng.permutation(len(iu))
        pairs = np.stack([iu[pick], ju[pick]], axis=1)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    pairs = pairs[start_ok(situation, candidates, pairs[:, 0], pairs[:, 1])]   # all at once: most pairs fail here
    # the diversity rule after the start checks: a pair they reject must not use up its grasp points' turn
    pairs = pairs[diverse_order(pairs, candidates.grasp_index, per_grasp_pair)[:k]]
    return pairs.reshape(-1, 2), time.perf_counter() - t


def verify_in_order(situation: Situation, candidates: GraspCandidates, pairs: np.ndarray, planner=None,
                    deadline: float = math.inf, max_planned: int | None = None,
                    accept: Callable[[Any], str | None] | None = None, fast_first: bool = False
                    ) -> tuple[Any, int, list[dict], float]:
    """Plan ``pairs`` in order until one is feasible and ``accept``-ed, ``max_planned`` pairs were searched past
    the planner's start checks and sound prefilters (pairs those prove infeasible, in milliseconds, do not count),
    or the monotonic ``deadline`` [s] passes; (result or None, its rank, what was tried, planner seconds without
    ``accept``'s). Pairs whose start is already invalid are skipped unplanned.

    ``accept(result)`` -> None takes a feasible pair; a string turns it down with that reason (verdict
    ``UNTIMED``; it counts as searched) and the next pair is planned. The mission times the transport there: a
    path the planner verified may still have no timing whose setpoints pass the dense re-check.

    ``fast_first``: the same pairs (the first ``max_planned`` searched), but each first by the fast judge (the
    planner without regions and the NLP: milliseconds to a second a pair), and only the pairs it leaves
    ``not_proved`` then by the full planner, in order. The first pair the fast judge verifies is taken even where
    the full planner would have found an earlier one; a feasible verdict is the same trajectory either way (both
    try the direct routes first). Each ``tried`` entry names its ``judge``."""
    from cograsp.runtime.drake_log import quiet_drake
    from cograsp.runtime.planning.formation import check_start
    from cograsp.runtime.planning.planner import CooperativePlanner

    quiet_drake()
    planner = planner or CooperativePlanner(situation, candidates)
    fast = planner.options._replace(regions=False) if fast_first else None
    t = time.perf_counter()
    tried: list[dict] = []
    deferred: list[tuple[int, int, int]] = []

    def attempt(rank: int, i: int, j: int, options, judge: str):
        res = planner.plan_pair(i, j, options)
        verdict = "feasible" if res.feasible else res.reason
        entry = {"rank": rank, "pair": [i, j], "verdict": verdict, "s": res.timings.get("total", math.nan),
                 "judge": judge}
        tried.append(entry)
        if res.feasible and accept is not None:
            t_accept = time.perf_counter()
            why = accept(res)
            entry["accept_s"] = time.perf_counter() - t_accept
            if why is not None:
                entry.update(verdict=UNTIMED, why=str(why))
                log.warning("verify rank %d pair (%d, %d): feasible but turned down: %s", rank, i, j, why)
        log.info("verify rank %d pair (%d, %d), %s judge: %s (%.2f s)", rank, i, j, judge, entry["verdict"],
                 res.timings.get("total", 0.0))
        return res, entry["verdict"]

    def done(res, rank):
        return res, rank, tried, time.perf_counter() - t - accept_seconds(tried)

    planned = 0
    for rank, (i, j) in enumerate(pairs, 1):
        if time.monotonic() > deadline:
            break
        i, j = int(i), int(j)
        if not check_start(situation, candidates, i, j).ok:
            tried.append({"rank": rank, "pair": [i, j], "verdict": "start", "s": 0.0})
            continue
        res, verdict = attempt(rank, i, j, fast, "fast" if fast_first else "full")
        if verdict == "feasible":
            return done(res, rank)
        if fast_first and verdict == "not_proved":
            deferred.append((rank, i, j))
        if is_search(verdict):
            planned += 1
            if max_planned is not None and planned >= max_planned:
                break
    for rank, i, j in deferred:
        if time.monotonic() > deadline:
            break
        res, verdict = attempt(rank, i, j, None, "full")
        if verdict == "feasible":
            return done(res, rank)
    return done(None, 0)


def decide(situation: Situation, candidates: GraspCandidates, k: int, order: str = "ranked", ranker=None,
           planner=None, seed: int = 0, deadline: float = math.inf, max_screened: int | None = None,
           per_grasp_pair: int | None = None, accept: Callable[[Any], str | None] | None = None,
           fast_first: bool = False) -> Decision:
    """Order the pairs, then verify them until one is feasible (and ``accept``-ed) or ``k`` were searched past the
    prefilters, looking at ``max_screened`` pairs at most (default ``k``: every pair counts); see
    :func:`pair_order` and :func:`verify_in_order` (``fast_first``)."""
    pairs, ranking_s = pair_order(situation, candidates, max(k, max_screened or k), order, ranker, seed,
                                  per_grasp_pair)
    result, rank, tried, planning_s = verify_in_order(situation, candidates, pairs, planner, deadline,
                                                      max_planned=k if max_screened else None, accept=accept,
                                                      fast_first=fast_first)
    return Decision(result, rank, tried, ranking_s if order == "ranked" else 0.0, planning_s, pairs)
