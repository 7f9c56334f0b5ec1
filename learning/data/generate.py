"""Generate a labelled dataset into a folder: ``generation.json``, ``shards/`` (one per situation), ``index.json``.

Situations are labelled test split first, then validation, then training (``labelling_order``). Resumable: a
shard that exists, reads intact and carries this run's config hash is skipped; a shard that does not
read (truncated, corrupted) is reported by name and labelled again; temporary files of a killed run are removed.
A killed run therefore loses at most the situations in flight. Shards are written by this process as results
arrive (workers need no shared file system).

Parallel: ``workers=0`` labels in this process; ``workers=N`` starts a Dask ``LocalCluster`` of N single-threaded
worker processes bound to 127.0.0.1 with no dashboard; ``scheduler="tcp://HOST:PORT"`` uses an existing cluster.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

from cograsp.learning.data.index import IndexResult, assign_splits, build_index
from cograsp.learning.data.label import SituationJob, label_situation
from cograsp.learning.data.shard import ShardError, read_shard, shard_name, write_shard
from cograsp.learning.data.spec import GenerationSpec, SpecError, config_hash, selected_situations, spec_to_json
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.progress import Progress

log = logging.getLogger(__name__)
GENERATION_NAME = "generation.json"


class GenerationReport(NamedTuple):
    """Attributes:
        selected: situations this run covers; skipped: already finished; generated: labelled now.
        redone: names of shards that did not read intact and were labelled again.
        failed: (situation name, error) of situations whose labelling raised (no shard; a rerun retries).
        pairs: pairs labelled now; seconds: wall time of the run; index: the index written at the end.
    """

    selected: int
    skipped: int
    generated: int
    redone: list[str]
    failed: list[tuple[str, str]]
    pairs: int
    seconds: float
    index: IndexResult


def _check_generation_file(out: Path, spec: GenerationSpec, chash: str, dataset_name: str) -> dict:
    path = out / GENERATION_NAME
    settings = spec.label_settings()
    if path.is_file():
        doc = json.loads(path.read_text())
        if doc.get("config_hash") != chash:
            old = doc.get("label_settings", {})
            diff = [f"{k}: {old.get(k)!r} there, {v!r} now" for k, v in settings.items() if old.get(k) != v]
            if doc.get("dataset_name") != dataset_name:
                diff.append(f"dataset: {doc.get('dataset_name')!r} there, {dataset_name!r} now")
            raise SpecError(f"{out} holds a dataset made with other settings (config hash {doc.get('config_hash')},"
                            f" this run {chash}; {'; '.join(diff) or 'the situations differ'}): use another --out")
        return doc
    return {"dataset_name": dataset_name, "config_hash": chash, "label_settings": settings, "runs": []}


def _pending(out: Path, jobs: list[SituationJob], chash: str) -> tuple[list[SituationJob], int, list[str]]:
    """(jobs still to label, shards already finished, names of bad shards found)."""
    todo, skipped, bad = [], 0, []
    for job in jobs:
        path = out / "shards" / shard_name(job.index, job.situation.content_hash())
        if path.exists():
            try:
                shard = read_shard(path)
                if shard.meta.get("config_hash") == chash:
                    skipped += 1
                    continue
                log.warning("%s: made with config hash %s, not %s: labelling again", path.name,
                            shard.meta.get("config_hash"), chash)
            except ShardError as exc:
                log.warning("bad shard %s (%s): labelling again", path.name, exc.why)
                bad.append(path.name)
        todo.append(job)
    return todo, skipped, bad


#: the order splits are labelled in: the situations that judge a model first, so that a run cut short still
#: gives complete test and validation splits
SPLIT_PRIORITY = {"novel": 0, "test": 1, "val": 2, "train": 3}


def labelling_order(jobs: list[SituationJob], spec: GenerationSpec) -> list[SituationJob]:
    """``jobs`` with the test split first, then validation, then training (each in dataset order), by the split
    the index gives once every selected situation is labelled (``cograsp.learning.data.index.assign_splits``)."""
    rows = [{"situation_hash": job.situation.content_hash()} for job in jobs]
    assign_splits(rows, spec.split, spec.seed)
    rank = [SPLIT_PRIORITY[r["split"]] for r in rows]
    return [jobs[k] for k in sorted(range(len(jobs)), key=lambda k: (rank[k], jobs[k].index))]


def _pairs_of(job: SituationJob) -> int:
    m = sample_grasp_candidates(job.situation).m
    n = m * (m - 1) // 2
    return n if job.spec.max_pairs is None else min(n, job.spec.max_pairs)


def serial_results(jobs: list, fn, what: str = "label") -> Iterator[tuple[object, object]]:
    """``fn(job)`` of every job in this process, in order; a job that raises yields its exception."""
    for job in jobs:
        try:
            yield job, fn(job)
        except Exception as exc:  # noqa: BLE001  (one situation's failure must not lose the others)
            log.exception("%s %s failed", what, job.situation.name)
            yield job, exc


def succeeded(results: Iterator[tuple[object, object]], failed: list[tuple[str, str]]
              ) -> Iterator[tuple[object, object]]:
    """The (job, result) pairs whose job did not raise; each one that did adds (situation name, error) to
    ``failed``."""
    for job, result in results:
        if isinstance(result, Exception):
            failed.append((job.situation.name, f"{type(result).__name__}: {result}"))
        else:
            yield job, result


def local_cluster(workers: int):
    """A Dask LocalCluster of ``workers`` single-threaded processes, every socket on 127.0.0.1, no dashboard."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        scheduler_port=0, dashboard_address=None, worker_dashboard_address=None,
                        silence_logs=logging.WARNING)


def dask_results(jobs: list, workers: int, scheduler: str | None, fn=label_situation, what: str = "label"
          ) -> Iterator[tuple[object, object]]:
    """``fn(job)`` of every job (``index``, ``config_hash`` and ``situation`` fields) on Dask workers, results as
    they complete. Ctrl-C (SIGINT) cancels what is pending and stops the cluster: the client would
    otherwise swallow the interrupt and carry on."""
    from distributed import Client, wait

    stop = threading.Event()
    old_handler = None
    if threading.current_thread() is threading.main_thread():
        old_handler = signal.signal(signal.SIGINT, lambda *_: stop.set())
    cluster = None if scheduler else local_cluster(workers)
    client = Client(scheduler) if scheduler else Client(cluster)
    pending: set = set()
    try:
        futures = {client.submit(fn, job, pure=False, key=f"{what}-{job.index}-{job.config_hash}"): job
                   for job in jobs}
        pending = set(futures)
        while pending:
            if stop.is_set():
                raise KeyboardInterrupt
            try:
                done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for future in done:
                job = futures[future]
                try:
                    yield job, future.result()
                except Exception as exc:  # noqa: BLE001
                    log.error("%s %s failed on a worker: %s", what, job.situation.name, exc)
                    yield job, exc
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
        if pending:
            client.cancel(list(pending))
        client.close()
        if cluster is not None:
            cluster.close()


def generate(spec: GenerationSpec, out: str | Path, *, workers: int = 0, scheduler: str | None = None,
             progress: bool = True, stream=None) -> GenerationReport:
    """Label the situations ``spec`` selects into ``out`` (see the module docstring)."""
    t0 = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    out = Path(out)
    cfg = spec.config()
    situations = list(cfg.situations())
    chash = config_hash(spec, cfg, situations)
    doc = _check_generation_file(out, spec, chash, cfg.name)
    (out / "shards").mkdir(parents=True, exist_ok=True)
    for tmp in (out / "shards").glob(".s*.npz.*.tmp"):  # a killed run's half-written shard
        tmp.unlink(missing_ok=True)
    doc["spec"] = spec_to_json(spec, out)
    atomic_write_bytes(out / GENERATION_NAME, (json.dumps(doc, indent=1) + "\n").encode())

    jobs = [SituationJob(k, s, spec, chash, cfg.name) for k, s in selected_situations(spec, situations)]
    todo, skipped, bad = _pending(out, labelling_order(jobs, spec), chash)
    n_pairs = sum(_pairs_of(job) for job in todo)
    stream = stream or sys.stderr
    if skipped:
        print(f"{skipped} of {len(jobs)} situations already labelled in {out}", file=stream)
    for name in bad:
        print(f"bad shard {name}: labelling it again", file=stream)

    generated, failed, pairs_done = 0, [], 0
    bar = Progress(n_pairs, "pairs planned", stream=stream) if progress else None
    if workers == 0 and not scheduler:
        on_pair = (lambda _lab: bar.update(1)) if bar else None
        results = serial_results(todo, lambda job: label_situation(job, on_pair=on_pair))
    else:
        results = dask_results(todo, workers, scheduler)
    try:
        for job, (meta, arrays) in succeeded(results, failed):
            write_shard(out / "shards" / shard_name(job.index, meta["situation_hash"]), meta, arrays)
            generated += 1
            pairs_done += len(arrays["label"])
            if bar is not None:
                if workers or scheduler:
                    bar.update(meta["sampling"]["pairs_planned"])
                bar.update(0, note=f"situations {generated + len(failed)}/{len(todo)}")
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)

    index = build_index(out, spec.split, spec.seed)
    seconds = time.perf_counter() - t0
    doc["runs"].append({"started": started, "seconds": seconds, "workers": workers, "scheduler": scheduler,
                        "selected": len(jobs), "skipped": skipped, "generated": generated, "pairs": pairs_done,
                        "failed": [name for name, _ in failed], "redone": bad, "spec": spec_to_json(spec, out)})
    atomic_write_bytes(out / GENERATION_NAME, (json.dumps(doc, indent=1) + "\n").encode())
    return GenerationReport(len(jobs), skipped, generated, bad, failed, pairs_done, seconds, index)
