"""Model-guided labels ("mining"): plan the pairs a CE model ranks highest among a dataset's unlabelled ones.

The mission verifies the ranker's top pairs in order, and its k is spent on the ones the planner rejects. A seeded
label sample seldom holds those pairs: most of its labels are the prefilter's proofs and a few pairs planned at
random. Mining plans, for each situation of a base dataset folder, the ``top`` pairs a model ranks highest among
the pairs that folder left unlabelled (past the start checks), exactly as ``cograsp data generate`` labels a pair
(planner, dense re-check, twin replay): the model's false positives become labelled hard negatives and its
unlabelled true positives become labels.

A mined folder is an overlay of its base: ``mined.json`` (base folder, model and its sha256, top, runs) and
``shards/`` (one per mined situation, named as in the base; stratum 0 holds the mined pairs, ``meta["mined"]``
their ranks). Training and evaluation read it as the base's samples with the mined labels added and the base's
splits (``cograsp.learning.train.samples_io``). Resumable like generation: a finished shard of the same settings is
skipped, a damaged one mined again.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.folders import MINED_NAME, dataset_situations, situation_of
from cograsp.learning.data.generate import GENERATION_NAME, dask_results, serial_results, succeeded
from cograsp.learning.data.index import load_index
from cograsp.learning.data.label import (
    LABEL_REASONS,
    TIMING_NAMES,
    label_pair,
    shard_arrays,
    situation_meta,
)
from cograsp.learning.data.shard import ShardError, read_shard, write_shard
from cograsp.learning.data.spec import REPLAY_VERSION, SpecError, spec_from_json
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.drake_log import quiet_drake
from cograsp.runtime.planning.planner import PLANNER_VERSION
from cograsp.runtime.progress import Progress
from cograsp.runtime.scene.situation import Situation

SPLITS = ("train", "val", "test", "novel")   # as a dataset index names them
DEFAULT_SPLITS = ("train",)  # validation and test stay as the base labelled them: model choice and reports compare


class MineJob(NamedTuple):
    """What a worker needs to mine one situation (pickled to Dask workers)."""

    index: int                 # the situation's place in the base dataset's order
    shard: str                 # the base shard's file name (the mined shard's too)
    situation: Situation
    labelled: np.ndarray       # (P, 2) pairs the base already labelled (i < j)
    model_path: str
    top: int
    planner_options: object    # the base's PlannerOptions (its budgets, regions in memory)
    config_hash: str
    dataset_name: str


class MineReport(NamedTuple):
    """Attributes: selected situations, skipped (already mined), mined now, failed (name, error), pairs planned
    now, of them feasible, wall seconds."""

    selected: int
    skipped: int
    mined: int
    failed: list[tuple[str, str]]
    pairs: int
    feasible: int
    seconds: float


def choose_pairs(ranked: np.ndarray, labelled: np.ndarray, m: int, top: int, start_ok) -> list[tuple[int, int, int]]:
    """The first ``top`` of ``ranked`` (P, 2) pairs, best first, that are not in ``labelled`` (L, 2) and pass
    ``start_ok(i, j)``: [(i, j, rank)] with i < j and rank the pair's place in ``ranked`` (1 = best)."""
    known = np.zeros((m, m), dtype=bool)
    if len(labelled):
        a, b = np.asarray(labelled, dtype=int).T
        known[a, b] = known[b, a] = True
    out = []
    for rank, (i, j) in enumerate(np.asarray(ranked, dtype=int), 1):
        if len(out) == top:
            break
        i, j = (int(i), int(j)) if i < j else (int(j), int(i))
        if i == j or known[i, j] or not start_ok(i, j):
            continue
        known[i, j] = known[j, i] = True
        out.append((i, j, rank))
    return out


def model_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def mine_situation(job: MineJob) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of one situation's mined shard."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.formation import check_start
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.ranking.sample import sample_from_situation

    quiet_drake()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    t0, cpu0 = time.perf_counter(), time.process_time()
    s = job.situation
    candidates = sample_grasp_candidates(s)
    planner = CooperativePlanner(s, candidates, options=job.planner_options)
    m = candidates.m
    n_all = m * (m - 1) // 2
    ranked = OnnxGraspRanker(job.model_path).rank(sample_from_situation(s, candidates), n_all).pairs
    chosen = choose_pairs(ranked, job.labelled, m, job.top,
                          lambda i, j: check_start(s, candidates, i, j).ok)
    setup = time.perf_counter() - t0
    planned = [label_pair(planner, i, j) for i, j, _ in chosen]
    arrays = shard_arrays(candidates, s.geometry.raster, [], planned, 0)
    meta = situation_meta(job) | {
        "planner_version": PLANNER_VERSION, "replay_version": REPLAY_VERSION, "m": int(m),
        "candidates_rejected": candidates.rejected,
        "raster_resolution": float(s.geometry.raster.resolution), "reasons": list(LABEL_REASONS),
        "timing_names": list(TIMING_NAMES),
        "sampling": {"mode": "mined", "pairs_total": n_all, "pairs_labelled": len(planned),
                     "pairs_planned": len(planned), "max_pairs": job.top,
                     "rule": f"the first {job.top} pairs of the model's ranking that the base left unlabelled and"
                             " that pass the start checks, planned in rank order",
                     "strata": [{"name": "the model's top-ranked unlabelled pairs",
                                 "total": n_all - len(job.labelled), "labelled": len(planned)}]},
        "mined": {"model": Path(job.model_path).name, "ranks": [r for _, _, r in chosen],
                  "base_labelled": len(job.labelled)},
        "run": {"started": started, "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - cpu0,
                "setup_seconds": setup, "pid": os.getpid(), "details": [lab.detail for lab in planned]},
    }
    return meta, arrays


def _settings(base: Path, model: Path, top: int) -> tuple[dict, dict]:
    """(what decides a situation's mined labels: the config hash covers it, not the splits or the subset; the
    base's generation.json)"""
    gen_path = base / GENERATION_NAME
    if not gen_path.is_file():
        raise SpecError(f"--data {base}: no {GENERATION_NAME} (mining needs a folder made by `cograsp data generate`)")
    gen = json.loads(gen_path.read_text())
    base_planner = gen.get("label_settings", {}).get("planner_version")
    if base_planner != PLANNER_VERSION:
        raise SpecError(f"--data {base}: labelled by {base_planner}, this code plans with {PLANNER_VERSION}: mined"
                        " labels would come from another planner (regenerate the base first)")
    settings = {"base_config_hash": gen["config_hash"], "model_sha256": model_sha256(model), "top": top,
                "planner_version": PLANNER_VERSION, "replay_version": REPLAY_VERSION,
                "base_replay_version": gen["label_settings"].get("replay_version")}
    return settings, gen


def _check_mined_file(out: Path, base: Path, model: Path, settings: dict, chash: str) -> dict:
    path = out / MINED_NAME
    if path.is_file():
        doc = json.loads(path.read_text())
        if doc.get("config_hash") != chash:
            old = doc.get("settings", {})
            diff = [f"{k}: {old.get(k)!r} there, {v!r} now" for k, v in settings.items() if old.get(k) != v]
            raise SpecError(f"{out} holds labels mined with other settings ({'; '.join(diff)}): use another --out")
        return doc
    return {"config_hash": chash, "base": os.path.relpath(base.resolve(), out.resolve()),
            "base_abs": str(base.resolve()), "model": str(model), "settings": settings, "runs": []}



def mine(model: str | Path, data: str | Path, out: str | Path, *, top: int = 20,
         splits: tuple[str, ...] = DEFAULT_SPLITS, workers: int = 0, max_situations: int | None = None,
         progress: bool = True, stream=None) -> MineReport:
    """Mine the situations of ``data`` in ``splits`` into ``out`` (see the module docstring)."""

    t0 = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    model, base, out = Path(model), Path(data), Path(out)
    if not model.is_file():
        raise SpecError(f"model: {model} is not a file (an exported CE model, .onnx)")
    if top < 1:
        raise SpecError(f"top: {top} pairs per situation; it must be >= 1")
    bad_splits = [s for s in splits if s not in SPLITS]
    if bad_splits or not splits:
        raise SpecError(f"splits: {bad_splits or 'none'} not allowed (allowed: {', '.join(SPLITS)})")
    settings, gen = _settings(base, model, top)
    chash = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    if out.resolve() == base.resolve():
        raise SpecError(f"--out {out} is the base folder: a mined folder is an overlay of its own")
    doc = _check_mined_file(out, base, model, settings, chash)
    (out / "shards").mkdir(parents=True, exist_ok=True)
    for tmp in (out / "shards").glob(".s*.npz.*.tmp"):
        tmp.unlink(missing_ok=True)
    atomic_write_bytes(out / MINED_NAME, (json.dumps(doc, indent=1) + "\n").encode())

    stream = stream or sys.stderr
    index = load_index(base)
    rows = [r for r in index["rows"] if r["split"] in splits]
    if max_situations is not None:
        rows = rows[:max_situations]
    situations = dataset_situations(base)
    options = spec_from_json(gen["spec"], base).planner_options()
    jobs, skipped = [], 0
    for row in rows:
        done = out / "shards" / row["shard"]
        if done.exists():
            try:
                if read_shard(done).meta.get("config_hash") == chash:
                    skipped += 1
                    continue
            except ShardError as exc:
                print(f"bad mined shard {done.name} ({exc.why}): mining it again", file=stream)
        shard = read_shard(base / "shards" / row["shard"])
        jobs.append(MineJob(int(shard.meta["index"]), row["shard"], situation_of(situations, shard),
                            shard.arrays["pairs"].astype(int), str(model.resolve()), top, options, chash,
                            gen.get("dataset_name", "")))
    if skipped:
        print(f"{skipped} of {len(rows)} situations already mined in {out}", file=stream)

    mined, failed, pairs, feasible = 0, [], 0, 0
    bar = Progress(len(jobs) * top, "pairs planned", stream=stream) if progress else None
    results = (serial_results(jobs, mine_situation, "mine") if workers == 0
               else dask_results(jobs, workers, None, fn=mine_situation, what="mine"))
    try:
        for job, (meta, arrays) in succeeded(results, failed):
            write_shard(out / "shards" / job.shard, meta, arrays)
            mined += 1
            pairs += len(arrays["label"])
            feasible += int((arrays["label"] == 1).sum())
            if bar is not None:
                bar.update(top, note=f"situations {mined + len(failed)}/{len(jobs)}, {feasible} feasible")
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)
    seconds = time.perf_counter() - t0
    doc["runs"].append({"started": started, "seconds": seconds, "workers": workers, "splits": list(splits),
                        "max_situations": max_situations, "selected": len(rows),
                        "skipped": skipped, "mined": mined, "pairs": pairs, "feasible": feasible,
                        "failed": [name for name, _ in failed]})
    atomic_write_bytes(out / MINED_NAME, (json.dumps(doc, indent=1) + "\n").encode())
    return MineReport(len(rows), skipped, mined, failed, pairs, feasible, seconds)
