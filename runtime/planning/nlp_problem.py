"""The NLP's input for one pair, built the way ``CooperativePlanner.plan_pair`` builds it (prefilter, warm path,
corridor, direct routes, region runs, segments), so the NLP stage can be timed and compared on its own
(bench/nlp.py).

It follows the planner's stages by calling the planner's own methods; it does not decide verdicts itself. A pair
the prefilter rejects or for which no region chain is found has no NLP input (None).
"""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from runtime.config.reader import atomic_write_bytes
from runtime.planning.bezier import Chain
from runtime.planning.formation import PairFormation
from runtime.planning.nlp import NlpOptions, SegmentRegions, solve_chain


class NlpProblem(NamedTuple):
    """Attributes:
        formation: the pair's formation.
        segments: regions of each of the M segments.
        warm: (M, 4, 7) warm-start control points along the corridor.
        goal_xy: (2,) object goal position [m].
        goal_yaw: object goal yaw [rad], or None when free.
        seconds: time spent building it (prefilter to segments) [s].
    """

    formation: PairFormation
    segments: list[SegmentRegions]
    warm: np.ndarray
    goal_xy: tuple[float, float]
    goal_yaw: float | None
    seconds: float


def nlp_problem(planner, i: int, j: int) -> NlpProblem | None:
    """The NLP input of pair (i, j) of ``planner`` (a ``CooperativePlanner``; regions it grows stay in its
    libraries, as in ``plan_pair``), or None when the pair ends before the NLP (prefilter, a direct route, the fine
    prefilter, blocked bases, no region chain). A pair a direct route verifies adds its object path to the planner's
    borrowed paths, as ``plan_pair`` does; pairs the NLP would verify do not (nothing is solved here)."""
    from runtime.planning import planner as planner_module

    t0 = time.perf_counter()
    run = planner_module._Run(i, j)
    formation, pre = planner.prefilter(i, j, want_path=False)
    if not pre.possible:
        return None
    if planner.options.fine_prefilter and not planner.fine_grid.check(formation, want_path=False).possible:
        return None
    pre = planner.grid.check(formation, want_path=True)
    corridor = planner.relaxer.relax(formation, pre.warm_path)
    # the stages of CooperativePlanner._plan_pair before regions and the NLP
    direct, stuck = planner._direct(run, formation, corridor, planner.options)
    direct = direct or planner._borrowed(run, formation)
    if direct is not None:
        if len(planner.object_paths) < planner_module.MAX_OBJECT_PATHS:
            _, q, _, _ = direct.chain.sample(4)
            poses = q[:, 4:7]
            planner.object_paths.append(poses[np.r_[True, np.abs(np.diff(poses, axis=0)).max(axis=1) > 1e-9]])
        return None
    if stuck < -planner.options.near_miss:
        return None
    # the same budget _solve_along gives the region stage
    planner._current_formation = formation
    planner._budget = {"base": planner_module.MAX_BASE_GROWTH_PER_PAIR,
                       "object": planner_module.MAX_OBJECT_GROWTH_PER_PAIR,
                       "deadline": time.perf_counter() + planner.options.regions_time_limit}
    try:
        path, runs = planner._assign_regions(corridor)
    except planner_module._NoRegion:
        return None
    finally:
        planner._budget = None
    segments, warm = planner._segments(path, runs)
    situation = planner.situation
    goal_yaw = None if situation.goal_yaw is None else float(situation.goal_yaw)
    return NlpProblem(formation, segments, warm, tuple(float(v) for v in situation.p_world_goal), goal_yaw,
                      time.perf_counter() - t0)


def save_problems(path: Path, problems: dict[tuple[int, int], NlpProblem]) -> None:
    """Write problems to one .npz file (atomically)."""
    arrays: dict[str, np.ndarray] = {}
    for (i, j), p in problems.items():
        key = f"{i}_{j}"
        f = p.formation
        arrays[f"{key}/formation"] = np.concatenate([
            [f.i, f.j], f.p_object_grasp.ravel(), f.p_object_base.ravel(), f.formation_radius, [f.max_yaw_change],
            f.q0, f.base_box, f.reach, f.yaw_range, f.bearing_range.ravel()])
        arrays[f"{key}/warm"] = p.warm
        arrays[f"{key}/goal"] = np.array([*p.goal_xy, np.nan if p.goal_yaw is None else p.goal_yaw, p.seconds])
        arrays[f"{key}/M"] = np.array(len(p.segments))
        for k, seg in enumerate(p.segments):
            for name, (A, b) in (("r0", seg.robots[0]), ("r1", seg.robots[1]), ("o", seg.object)):
                arrays[f"{key}/{k}/{name}A"] = A
                arrays[f"{key}/{k}/{name}b"] = b
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_problems(path: Path) -> dict[tuple[int, int], NlpProblem]:
    """Read what ``save_problems`` wrote."""
    data = np.load(Path(path))
    keys = sorted({name.split("/")[0] for name in data.files}, key=lambda s: tuple(int(v) for v in s.split("_")))
    out = {}
    for key in keys:
        v = data[f"{key}/formation"]
        formation = PairFormation(
            i=int(v[0]), j=int(v[1]), p_object_grasp=v[2:6].reshape(2, 2), p_object_base=v[6:10].reshape(2, 2),
            formation_radius=v[10:12].copy(), max_yaw_change=float(v[12]), q0=v[13:20].copy(),
            base_box=v[20:22].copy(), reach=(float(v[22]), float(v[23])),
            **({} if len(v) < 30 else {"yaw_range": (float(v[24]), float(v[25])),
                                       "bearing_range": v[26:30].reshape(2, 2).copy()}))
        segments = []
        for k in range(int(data[f"{key}/M"])):
            r0, r1, o = ((data[f"{key}/{k}/{name}A"], data[f"{key}/{k}/{name}b"]) for name in ("r0", "r1", "o"))
            segments.append(SegmentRegions((r0, r1), o))
        goal = data[f"{key}/goal"]
        goal_yaw = None if np.isnan(goal[2]) else float(goal[2])
        i, j = (int(s) for s in key.split("_"))
        out[(i, j)] = NlpProblem(formation, segments, data[f"{key}/warm"], (float(goal[0]), float(goal[1])),
                                 goal_yaw, float(goal[3]))
    return out


#: the planner's NLP attempts in order: (solver, straightened warm start) (PlannerOptions.attempts = 3)
PLANNER_ATTEMPTS = (("snopt", False), ("snopt", True), ("ipopt", False))


class StageResult(NamedTuple):
    """Attributes:
        verdict: "feasible", "recheck_failed" or "nlp_infeasible" (the planner's reasons for this stage).
        chain: the re-checked chain, or None.
        attempts: NLP attempts made.
        nlp_seconds, recheck_seconds: time in the solver calls and in the re-checks [s].
        statuses: each attempt's solver and status.
    """

    verdict: str
    chain: Chain | None
    attempts: int
    nlp_seconds: float
    recheck_seconds: float
    statuses: list[str]


def straightened(warm: np.ndarray) -> np.ndarray:
    """The second warm start (as the planner's): the same segment end points with zero tangents."""
    out = np.array(warm, dtype=float)
    out[:, 1] = out[:, 0]
    out[:, 2] = out[:, 3]
    return out


def solve_stage(situation, problem: NlpProblem, options: NlpOptions = NlpOptions(),
                attempts: tuple[tuple[str, bool], ...] = PLANNER_ATTEMPTS, recheck_samples: int = 50) -> StageResult:
    """The planner's NLP stage on one problem: attempts in order, each solution re-checked, the first verified one
    returned. With ``options.stop_when_hopeless``, a failed attempt that ended with the solver's infeasibility exit
    or its iteration limit (``NlpResult.hopeless``) ends the stage: no later attempt is made."""
    from runtime.planning.recheck import recheck

    nlp_s = check_s = 0.0
    statuses: list[str] = []
    last_check = None
    made = 0
    for solver, straight in attempts:
        made += 1
        guess = straightened(problem.warm) if straight else problem.warm
        res = solve_chain(problem.formation, problem.segments, guess, problem.goal_xy, problem.goal_yaw,
                          options._replace(solver=solver))
        nlp_s += res.seconds
        statuses.append(f"{solver}{'/straightened' if straight else ''}: {res.status}")
        if not res.success:
            if options.stop_when_hopeless and res.hopeless:
                break
            continue
        t = time.perf_counter()
        last_check = recheck(situation, problem.formation, res.chain, recheck_samples)
        check_s += time.perf_counter() - t
        if last_check.ok:
            return StageResult("feasible", res.chain, made, nlp_s, check_s, statuses)
        statuses[-1] += " (re-check failed)"
    verdict = "recheck_failed" if last_check is not None else "nlp_infeasible"
    return StageResult(verdict, None, made, nlp_s, check_s, statuses)
