"""Audit a generated dataset's labels on seeded random samples; writes ``FOLDER/audit.json`` for the card.

- Feasible labels: the stored trajectory is re-checked with the planner's dense re-check at twice its samples
  (100 per segment) and replayed in the twin in full (not stopping at the first report); both must be clean.
- Infeasible labels: the pair is planned again by a fresh planner with ``factor`` times the budgets (the per-pair
  caps on regions grown and corridor points inserted, the module constants of ``cograsp.runtime.planning.region_chain``,
  set for the audit only; the NLP iteration limits; any wall-clock limits the labels had), and a trajectory it finds
  is replayed; a clean one makes the label a false negative. (A fresh planner lacks the regions that the pairs
  planned before this one grew in the label's run.) Reasons that
  are proofs (start checks, ``no_corridor``) can only come back the same; the rate is reported over all sampled
  infeasible labels and over the non-proof reasons alone.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import time
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.folders import dataset_situations, generation_folder, situation_of
from cograsp.learning.data.generate import GENERATION_NAME
from cograsp.learning.data.label import label_pair, replay_quietly
from cograsp.learning.data.shard import Shard, ShardError, read_shard, shard_paths
from cograsp.learning.data.spec import SpecError, spec_from_json
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.drake_log import quiet_drake
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.formation import pair_formation
from cograsp.runtime.planning.planner import PROOF_REASONS, CooperativePlanner
from cograsp.runtime.planning.recheck import recheck
from cograsp.runtime.scene.situation import Situation
from cograsp.sim_twin.replay import as_replayed, grasp_indices_of

AUDIT_NAME = "audit.json"
RECHECK_SAMPLES = 100


class AuditResult(NamedTuple):
    feasible: list[dict]
    infeasible: list[dict]
    seconds: float
    path: Path

    @property
    def feasible_failed(self) -> int:
        return sum(not r["clean"] for r in self.feasible)

    @property
    def false_negatives(self) -> int:
        return sum(r["false_negative"] for r in self.infeasible)

    def summary(self) -> str:
        nf, ni = len(self.feasible), len(self.infeasible)
        non_proof = [r for r in self.infeasible if r["reason"] not in PROOF_REASONS]
        fn_np = sum(r["false_negative"] for r in non_proof)
        proofs = len(self.infeasible) - len(non_proof)
        return (f"audit: {nf - self.feasible_failed}/{nf} feasible labels re-check and replay clean;"
                f" {self.false_negatives}/{ni} infeasible labels were false negatives"
                f" ({fn_np}/{len(non_proof)} with non-proof reasons, {self.false_negatives - fn_np}/{proofs} proofs);"
                f" {self.seconds:.0f} s -> {self.path}")


PLANNER_CAPS = ("MAX_BASE_GROWTH_PER_PAIR", "MAX_OBJECT_GROWTH_PER_PAIR", "MAX_GROWN_PER_PATH", "MAX_INSERTED_POINTS")


@contextlib.contextmanager
def larger_planner_caps(factor: float):
    """The region chain's per-pair count caps times ``factor`` while inside (this process only; restored after)."""
    from cograsp.runtime.planning import region_chain

    old = {name: getattr(region_chain, name) for name in PLANNER_CAPS}
    try:
        for name, v in old.items():
            setattr(region_chain, name, int(math.ceil(factor * v)))
        yield
    finally:
        for name, v in old.items():
            setattr(region_chain, name, v)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _pool(shards: list[Shard], which: str) -> list[tuple[int, int]]:
    """(shard number, labelled pair number) of every label of a kind: feasible, proof (infeasible by a start check
    or the prefilter) or non_proof (infeasible for any other reason)."""
    out = []
    for s, sh in enumerate(shards):
        reasons = sh.reasons()
        for k, r in enumerate(reasons):
            kind = "feasible" if r == "" else "proof" if r in PROOF_REASONS else "non_proof"
            if kind == which:
                out.append((s, k))
    return out


def _sample(pool: list[tuple[int, int]], n: int, rng) -> list[tuple[int, int]]:
    if len(pool) > n:
        pool = [pool[p] for p in sorted(rng.choice(len(pool), n, replace=False))]
    return pool


def audit(folder: str | Path, *, n_feasible: int = 20, n_infeasible: int = 20, n_proofs: int = 10,
          factor: float = 4.0, seed: int = 0) -> AuditResult:
    """Audit seeded samples: ``n_feasible`` feasible labels, ``n_infeasible`` infeasible labels with a non-proof
    reason and ``n_proofs`` with a proof reason (sampled apart, since proofs are most labels and cannot be wrong
    unless the prefilter is); see the module docstring."""
    folder = Path(folder)
    quiet_drake()
    t0 = time.perf_counter()
    shards = []
    for path in shard_paths(folder):
        try:
            shards.append(read_shard(path))
        except ShardError:
            continue  # the card reports bad shards; the audit samples the intact ones
    if not shards:
        raise SpecError(f"{folder}: no intact shards to audit")
    rng = np.random.default_rng([seed, 3])
    every: list[Situation] = []

    def sit(s: int) -> Situation:
        if not every:
            every.extend(dataset_situations(folder))
        return situation_of(every, shards[s])

    @functools.cache
    def base_label_settings() -> dict:
        return json.loads((generation_folder(folder) / GENERATION_NAME).read_text())["label_settings"]

    feasible_rows = []
    for s, k in _sample(_pool(shards, "feasible"), n_feasible, rng):
        sh = shards[s]
        i, j = (int(v) for v in sh.arrays["pairs"][k])
        situation = sit(s)
        candidates = sample_grasp_candidates(situation)
        same_candidates = bool(np.array_equal(candidates.configs, sh.arrays["candidates"]))
        chain = sh.chain(k)
        formation = pair_formation(situation, candidates, i, j)
        check = recheck(situation, formation, chain, RECHECK_SAMPLES)
        report = replay_quietly(*as_replayed(situation, chain), grasp_indices_of(situation, formation.p_object_grasp))
        feasible_rows.append({
            "shard": sh.path.name, "pair": [i, j], "candidates_match": same_candidates, "recheck_ok": check.ok,
            "recheck_first": check.first.kind if check.first else None, "replay_clean": report.clean,
            "replay_first": report.first.describe().strip() if report.first else None,
            "clean": same_candidates and check.ok and report.clean})

    infeasible_rows = []
    by_shard: dict[int, list[int]] = defaultdict(list)
    pools = {kind: _pool(shards, kind) for kind in ("non_proof", "proof")}
    for kind, n in (("non_proof", n_infeasible), ("proof", n_proofs)):
        for s, k in _sample(pools[kind], n, rng):
            by_shard[s].append(k)
    for s, ks in sorted(by_shard.items()):
        sh = shards[s]
        situation = sit(s)
        # a mined shard was planned with its base's settings
        st = sh.meta.get("settings") or base_label_settings()
        options = spec_from_json({"dataset": "", **st}).planner_options(factor)
        options = options._replace(nlp=options.nlp._replace(
            major_iterations=int(factor * options.nlp.major_iterations),
            minor_iterations=int(factor * options.nlp.minor_iterations)))
        planner = CooperativePlanner(situation, options=options)
        reasons = sh.reasons()
        for k in ks:
            i, j = (int(v) for v in sh.arrays["pairs"][k])
            t = time.perf_counter()
            with larger_planner_caps(factor):
                lab = label_pair(planner, i, j)
            infeasible_rows.append({"shard": sh.path.name, "pair": [i, j], "reason": reasons[k],
                                    "replanned": lab.reason or "feasible", "false_negative": lab.feasible,
                                    "seconds": time.perf_counter() - t})

    seconds = time.perf_counter() - t0
    rates = {}
    for kind in ("non_proof", "proof"):
        rows = [r for r in infeasible_rows if (r["reason"] in PROOF_REASONS) == (kind == "proof")]
        k = sum(r["false_negative"] for r in rows)
        rates[kind] = [k, len(rows), *wilson(k, len(rows))]
    # all infeasible labels: each kind's rate weighted by its share of the infeasible labels
    sizes = {kind: len(p) for kind, p in pools.items()}
    total = sum(sizes.values())
    est = sum(sizes[kd] * rates[kd][0] / rates[kd][1] for kd in rates if rates[kd][1]) / total if total else 0.0
    doc = {"seed": seed, "factor": factor, "recheck_samples": RECHECK_SAMPLES, "seconds": seconds,
           "feasible": feasible_rows, "infeasible": infeasible_rows, "infeasible_labels": sizes,
           "false_negative_rate": rates | {"all_estimated": est}}
    path = atomic_write_bytes(folder / AUDIT_NAME, (json.dumps(doc, indent=1) + "\n").encode())
    return AuditResult(feasible_rows, infeasible_rows, seconds, path)
