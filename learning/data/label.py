"""Label one situation: candidates (App. A), the occupancy raster, and a verdict for a seeded sample of its
unordered pairs (the robots are identical, so (i, j) and (j, i) share one label).

A pair is feasible only when the planner returns a trajectory that passed its dense re-check and the trajectory
replays clean in the PyBullet twin; a planned pair whose replay reports a contact is infeasible with the reason
``replay_<kind>``. Every situation gets a planner of its own with regions in memory only
(``PlannerOptions(use_cache=False)``), and pairs are planned in the seeded sample's order, so a situation's labels
do not depend on what else was generated before it, in which process, or in what order.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.spec import REPLAY_VERSION, GenerationSpec, pair_sample
from cograsp.runtime.drake_log import quiet_drake
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.planner import PLANNER_VERSION, REASONS, CooperativePlanner, PlanResult
from cograsp.runtime.scene.situation import Situation
from cograsp.sim_twin.replay import KINDS as REPLAY_KINDS
from cograsp.sim_twin.replay import as_replayed, grasp_indices_of, replay

#: every reason a label can carry, in code order (shard ``reason`` indexes this list)
LABEL_REASONS = tuple(REASONS) + tuple(f"replay_{k}" for k in REPLAY_KINDS)
TIMING_NAMES = ("prefilter", "corridor", "regions", "nlp", "recheck", "replay", "total", "warm_path", "direct",
                "shifted", "borrowed", "fine_prefilter")
#: the stages the fast judge runs (its shards keep these timings only: a complete shard holds every pair)
FAST_TIMING_NAMES = ("prefilter", "fine_prefilter", "warm_path", "corridor", "direct", "shifted", "borrowed", "total")


class SituationJob(NamedTuple):
    """What a worker needs to label one situation (pickled to Dask workers)."""

    index: int
    situation: Situation
    spec: GenerationSpec
    config_hash: str
    dataset_name: str


class PairLabel(NamedTuple):
    i: int
    j: int
    feasible: bool
    reason: str
    detail: str
    plan: PlanResult
    replay_time: float       # [s] first twin report, NaN when clean or not replayed
    replay_seconds: float    # wall time of the replay


def situation_meta(job: SituationJob) -> dict:
    s = job.situation
    T = s.T_world_object_start
    return {
        "dataset": job.dataset_name, "index": job.index, "situation": s.name, "situation_hash": s.content_hash(),
        "scene": s.scene.name, "object": s.object.name, "table": s.start_table,
        "start": [float(T.x), float(T.y), float(T.yaw)], "goal": [float(v) for v in s.p_world_goal],
        "goal_yaw": s.goal_yaw, "goal_room": s.goal_room, "config_hash": job.config_hash,
    }


def label_pair(planner: CooperativePlanner, i: int, j: int, replay: bool = True) -> PairLabel:
    """Plan (i, j); replay a planned trajectory in the twin (stopping at its first report) unless ``replay`` is
    False (the fast judge)."""
    plan = planner.plan_pair(int(i), int(j))
    if not plan.feasible or not replay:
        return PairLabel(plan.i, plan.j, plan.feasible, plan.reason, plan.detail, plan, float("nan"), 0.0)
    t = time.perf_counter()
    situation = planner.situation
    grasps = grasp_indices_of(situation, plan.formation.p_object_grasp)
    report = replay_quietly(*as_replayed(situation, plan.chain), grasps, stop_at_first=True)
    seconds = time.perf_counter() - t
    if report.clean:
        return PairLabel(plan.i, plan.j, True, "", plan.detail, plan, float("nan"), seconds)
    first = report.first
    return PairLabel(plan.i, plan.j, False, f"replay_{first.kind}", first.describe().strip(), plan, first.time,
                     seconds)


@contextlib.contextmanager
def native_stdout_silenced():
    """Send file descriptor 1 to /dev/null for a while: PyBullet's C code prints ``argv[0]=`` on every connect,
    which would break the progress bar and fill worker logs."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def replay_quietly(situation: Situation, chain, grasps: tuple[int, int], **kwargs):
    """``cograsp.sim_twin.replay.replay`` without PyBullet's prints on stdout."""
    with native_stdout_silenced():
        return replay(situation, chain, grasps, **kwargs)


ORDER_RULE = ("numpy default_rng([seed, int(situation_hash, 16) % 2**63]).permutation of the unordered pairs in"
              " np.triu_indices(m, 1) order")


def sampling_meta(spec: GenerationSpec, n_all: int, n: int, n_proven: int, n_possible: int | None,
                  n_planned: int) -> dict:
    """What was sampled, with its strata: ``stratum`` k of a labelled pair indexes ``strata``, each with how many
    pairs it holds in all and how many of them were labelled (a uniform sample within the stratum)."""
    common = {"mode": spec.sampling, "pairs_total": n_all, "pairs_labelled": n, "pairs_unlabelled": n_all - n,
              "pairs_planned": n_planned, "max_pairs": spec.max_pairs, "seed": spec.seed}
    if spec.sampling == "uniform":
        return common | {"rule": f"{ORDER_RULE}, the first max_pairs planned in that order",
                         "strata": [{"name": "all pairs", "total": n_all, "labelled": n}]}
    return common | {"rule": f"start checks and prefilter on every pair; of the pairs they leave possible, in"
                             f" {ORDER_RULE}, the first max_pairs planned in that order",
                     "strata": [{"name": "proven infeasible (start checks, prefilter)", "total": n_proven,
                                 "labelled": n_proven},
                                {"name": "possible after the prefilter", "total": n_possible,
                                 "labelled": n_planned}]}


def label_situation(job: SituationJob, on_pair: Callable[[PairLabel], None] | None = None
                    ) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of the situation's shard (see ``cograsp.learning.data.shard``); ``on_pair`` sees every label."""
    quiet_drake()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    t0, cpu0 = time.perf_counter(), time.process_time()
    s, spec = job.situation, job.spec
    candidates = sample_grasp_candidates(s)
    raster = s.geometry.raster
    planner = CooperativePlanner(s, candidates, options=spec.planner_options())
    order = pair_sample(candidates.m, None, spec.seed, s.content_hash())  # every pair, in the seeded order
    proven: list[tuple[int, int, str, str, float]] = []
    if spec.sampling == "uniform":
        to_plan = order[: spec.max_pairs] if spec.max_pairs is not None else order
        possible_total = None
    else:  # the cheap sound checks on every pair, then a sample of the pairs they leave possible
        possible = []
        for i, j in order:
            t = time.perf_counter()
            _, pre = planner.prefilter(int(i), int(j))
            if pre.possible:
                possible.append((i, j))
            else:
                proven.append((int(i), int(j), pre.reason, pre.detail, time.perf_counter() - t))
        possible_total = len(possible)
        to_plan = np.array(possible[: spec.max_pairs] if spec.max_pairs is not None else possible,
                           dtype=np.int32).reshape(-1, 2)
    setup = time.perf_counter() - t0

    planned = []
    fast = spec.judge == "fast"
    for i, j in to_plan:
        planned.append(label_pair(planner, int(i), int(j), replay=not fast))
        if on_pair is not None:
            on_pair(planned[-1])
    timing_names = FAST_TIMING_NAMES if fast else TIMING_NAMES
    arrays = shard_arrays(candidates, raster, proven, planned, 0 if spec.sampling == "uniform" else 1,
                          timing_names=timing_names, trajectories=not fast)
    n_all = candidates.m * (candidates.m - 1) // 2
    n = len(proven) + len(planned)
    run = {"started": started, "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - cpu0,
           "setup_seconds": setup, "host": platform.node(), "pid": os.getpid()}
    if not fast:  # a complete shard keeps no per-pair text: a pair can be planned again for its detail
        run["details"] = [p[3] for p in proven] + [lab.detail for lab in planned]
    meta = situation_meta(job) | {
        "planner_version": PLANNER_VERSION, "m": int(candidates.m),
        "candidates_rejected": candidates.rejected,
        "raster_resolution": float(raster.resolution), "reasons": list(LABEL_REASONS),
        "timing_names": list(timing_names), "judge": spec.judge,
        "sampling": sampling_meta(spec, n_all, n, len(proven), possible_total, len(to_plan)),
        "settings": spec.label_settings(),
        # wall seconds, and the CPU seconds of this process (what a core costs, whatever else the machine runs)
        "run": run,
    }
    if not fast:
        meta["replay_version"] = REPLAY_VERSION
    return meta, arrays


def shard_arrays(candidates, raster, proven: list[tuple[int, int, str, str, float]], planned: list[PairLabel],
                 planned_stratum: int, timing_names: tuple[str, ...] = TIMING_NAMES,
                 trajectories: bool = True) -> dict[str, np.ndarray]:
    """A shard's arrays (``cograsp.learning.data.shard``): the pairs ``proven`` infeasible by the cheap checks (i, j,
    reason, detail, seconds; stratum 0) first, then the ``planned`` labels (stratum ``planned_stratum``), with
    the stage timings ``timing_names``; ``trajectories``: keep the planned chains. Without them (the fast
    judge's shards: a pair can be planned again) the rows are sorted by pair (i, then j) and the timings kept
    as float16, which keeps a complete shard small."""
    TIMING_NAMES = timing_names  # noqa: N806  (the columns of this shard)
    n = len(proven) + len(planned)
    pairs = np.zeros((n, 2), dtype=np.int32)
    stratum = np.zeros(n, dtype=np.int8)
    label = np.zeros(n, dtype=np.int8)
    reason = np.full(n, -1, dtype=np.int8)
    attempts = np.zeros(n, dtype=np.int8)
    timings = np.zeros((n, len(TIMING_NAMES)), dtype=np.float32)
    replay_time = np.full(n, np.nan)
    traj_h = np.full(n, np.nan)
    offsets = np.zeros(n + 1, dtype=np.int32)
    controls: list[np.ndarray] = []
    for k, (i, j, why, _detail, seconds) in enumerate(proven):
        pairs[k] = i, j
        reason[k] = LABEL_REASONS.index(why)
        timings[k, TIMING_NAMES.index("prefilter")] = timings[k, TIMING_NAMES.index("total")] = seconds
    for k, lab in enumerate(planned, start=len(proven)):
        pairs[k] = lab.i, lab.j
        stratum[k] = planned_stratum
        label[k] = 1 if lab.feasible else 0
        reason[k] = -1 if lab.feasible else LABEL_REASONS.index(lab.reason)
        attempts[k] = lab.plan.attempts
        tm = dict(lab.plan.timings, replay=lab.replay_seconds)
        tm["total"] = tm.get("total", 0.0) + lab.replay_seconds
        timings[k] = [tm.get(name, 0.0) for name in TIMING_NAMES]
        replay_time[k] = lab.replay_time
        chain = lab.plan.chain if trajectories else None
        offsets[k + 1] = offsets[k] + (len(chain.control_points) if chain is not None else 0)
        if chain is not None:
            controls.append(np.asarray(chain.control_points, dtype=float))
            traj_h[k] = chain.h
    per_pair = {"pairs": pairs, "stratum": stratum, "label": label, "reason": reason, "attempts": attempts,
                "traj_h": traj_h, "replay_time": replay_time, "timings": timings}
    if not trajectories:
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        per_pair = {k: v[order] for k, v in per_pair.items()}
        per_pair["timings"] = per_pair["timings"].astype(np.float16)
    return {
        "candidates": candidates.configs.astype(float), "grasp_index": candidates.grasp_index.astype(np.int16),
        "sample_index": candidates.sample_index.astype(np.int16),
        "raster": np.asarray(raster.occupied, dtype=bool), "raster_origin": np.asarray(raster.origin, dtype=float),
        "traj_offsets": offsets,
        "traj_control": np.concatenate(controls) if controls else np.zeros((0, 4, 7)),
        **per_pair,
    }
