"""Fidelity audit of a fast-judge folder: the full judge re-labels a seeded sample of the pairs past the prefilter
and the result is a confusion matrix (fast against full), written to ``FOLDER/fidelity.json`` for the card.

The sample: the pairs whose fast label is not a proof (start checks, the prefilters: ``PROOF_REASONS``), spread
evenly over the situations (at most ``ceil(sample / situations)`` from each, seeded), so that every scene, object
and table of the folder is in it; half from each situation's feasible labels, which are rare, and the rest from
its other non-proof labels, each row weighted by the labels it stands for (``sample_pairs``).

Per sampled pair, in each situation's own seeded plan order (``Shard.plan_order``; the direct routes borrow the
object paths of earlier feasible pairs, so those are planned again first, at most ``MAX_OBJECT_PATHS`` of them):
- the **fast judge again** (``PlannerOptions(regions=False)``), which must give the stored label (the labels are
  reproducible), and, when it calls the pair feasible, the **twin's replay of its trajectory** (carried as the
  labels' full judge carries it): the replay-clean rate of the arm-aware planner;
- the **full judge** (regions and the NLP, then the replay, ``cograsp.learning.data.label.label_pair``), with regions
  grown only for the sampled pairs of the situation. It plans the same earlier feasible pairs first (without a
  replay), so both judges borrow from the same object paths.

Rates (weighted): fast feasible but full infeasible, over the fast judge's feasible labels; fast infeasible but
full feasible, over the full judge's feasible labels; each with a Wilson 95 % interval at the effective sample
size. A fast-feasible pair whose own trajectory replays clean is feasible whatever the full judge found (the
trajectory is a witness), so ``fast_feasible_unwitnessed`` also counts the fast feasible, full infeasible pairs
whose trajectory does not replay clean: the fast labels that nothing confirms.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.audit import wilson
from cograsp.learning.data.folders import dataset_situations, situation_of
from cograsp.learning.data.label import label_pair, replay_quietly
from cograsp.learning.data.shard import ShardError, read_shard, shard_paths
from cograsp.learning.data.spec import SpecError
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.drake_log import quiet_drake
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.planner import MAX_OBJECT_PATHS, PROOF_REASONS, CooperativePlanner, PlannerOptions
from cograsp.runtime.progress import Progress
from cograsp.sim_twin.replay import as_replayed, grasp_indices_of

FIDELITY_NAME = "fidelity.json"


class FidelityResult(NamedTuple):
    """Attributes:
        rows: one dict per sampled pair (situation, i, j, fast and full verdicts, replay of the fast trajectory).
        confusion: {"fast_feasible": {"full_feasible": n, "full_infeasible": n}, "fast_infeasible": {...}}.
        seconds: wall time; path: the JSON written.
    """

    rows: list[dict]
    confusion: dict
    seconds: float
    path: Path

    def rates(self) -> dict:
        """The three rates, each weighted by the rows' ``weight`` (how many labels of its stratum and situation
        a sampled row stands for), so that the feasible labels' larger share of the sample does not bias them."""
        w = np.array([r.get("weight", 1.0) for r in self.rows], dtype=float)
        fast = np.array([r["fast_feasible"] for r in self.rows], dtype=bool)
        full = np.array([r["full_feasible"] for r in self.rows], dtype=bool)
        clean = np.array([bool(r["fast_replay_clean"]) for r in self.rows], dtype=bool)
        return {
            "fast_feasible_full_infeasible": _rate(fast & ~full, fast, w),
            "fast_infeasible_full_feasible": _rate(~fast & full, full, w),
            "fast_feasible_replay_clean": _rate(fast & clean, fast, w),
            "fast_feasible_unwitnessed": _rate(fast & ~full & ~clean, fast, w),
        }

    def summary(self) -> str:
        r = self.rates()
        situations = len({row["situation"] for row in self.rows})

        def line(name, x):
            return (f"  {name}: {x['k']} of {x['n']} = {100 * x['rate']:.1f} % (95 % CI {100 * x['lo']:.1f}-"
                    f"{100 * x['hi']:.1f} %)")

        return "\n".join([f"fidelity audit: {len(self.rows)} pairs of {situations} situations, {self.seconds:.0f} s",
                          line("fast feasible, full infeasible (of fast feasible)",
                               r["fast_feasible_full_infeasible"]),
                          line("fast infeasible, full feasible (of full feasible)",
                               r["fast_infeasible_full_feasible"]),
                          line("fast feasible pairs whose trajectory replays clean", r["fast_feasible_replay_clean"]),
                          line("fast feasible, full infeasible and the fast trajectory not clean",
                               r["fast_feasible_unwitnessed"]),
                          f"wrote {self.path}"])


def _rate(hit: np.ndarray, of: np.ndarray, weight: np.ndarray) -> dict:
    """The weighted share of rows ``of`` (bool (n,)) that are ``hit``: ``k`` and ``n`` are the sampled rows,
    ``rate`` the weighted share, (``lo``, ``hi``) a 95 % Wilson interval at the sample's effective size (Kish)."""
    k, n = int(np.count_nonzero(hit & of)), int(np.count_nonzero(of))
    if n == 0:
        return {"k": 0, "n": 0, "rate": float("nan"), "lo": 0.0, "hi": 1.0}
    w = weight[of]
    rate = float(weight[hit & of].sum() / w.sum())
    n_eff = float(w.sum() ** 2 / (w ** 2).sum())
    lo, hi = wilson(rate * n_eff, n_eff)
    return {"k": k, "n": n, "rate": rate, "lo": lo, "hi": hi}


def sample_pairs(shards: list, n: int, seed: int) -> list[tuple[int, dict[int, float]]]:
    """(shard number, {labelled row: weight}) of a seeded sample of about ``n`` non-proof labels, at most
    ``ceil(n / shards)`` from each shard: half of them (or all there are) from its feasible labels, the rest from
    its other non-proof labels (``not_proved``, ``bases_blocked``, ...). Feasible labels are rare, and the
    fast-feasible rates need them. A row's weight is its stratum's size over the rows drawn from it."""
    rng = np.random.default_rng([seed, 7])
    per = int(math.ceil(n / max(len(shards), 1)))
    out = []
    for s, sh in enumerate(shards):
        reasons = sh.reasons()
        feasible = [k for k, r in enumerate(reasons) if r == ""]
        other = [k for k, r in enumerate(reasons) if r and r not in PROOF_REASONS]
        take_f = min(len(feasible), int(math.ceil(per / 2)))
        take_o = min(len(other), per - take_f)
        rows: dict[int, float] = {}
        for pool, take in ((feasible, take_f), (other, take_o)):
            if take:
                for k in rng.choice(pool, take, replace=False):
                    rows[int(k)] = len(pool) / take
        if rows:
            out.append((s, dict(sorted(rows.items()))))
    return out


def fidelity_audit(folder: str | Path, *, sample: int = 1000, seed: int = 0, progress: bool = True
                   ) -> FidelityResult:
    """The fidelity audit of a fast-judge folder (see the module docstring)."""
    folder = Path(folder)
    quiet_drake()
    t0 = time.perf_counter()
    shards = []
    for path in shard_paths(folder):
        try:
            sh = read_shard(path)
        except ShardError:
            continue   # the card reports bad shards; the audit samples the intact ones
        if sh.meta.get("judge") != "fast":
            raise SpecError(f"{path}: labelled by the {sh.meta.get('judge', 'full')!r} judge; the fidelity audit"
                            " compares fast labels with the full judge")
        shards.append(sh)
    if not shards:
        raise SpecError(f"{folder}: no intact shards to audit")
    situations = dataset_situations(folder)
    picked = sample_pairs(shards, sample, seed)
    rows: list[dict] = []
    bar = Progress(sum(len(p) for _, p in picked), "pairs audited") if progress else None
    try:
        for s, ks in picked:
            sh = shards[s]
            situation = situation_of(situations, sh)
            candidates = sample_grasp_candidates(situation)
            if not np.allclose(candidates.configs, sh.arrays["candidates"]):
                raise SpecError(f"{sh.path.name}: the candidates differ from the labelled ones")
            fast = CooperativePlanner(situation, candidates, PlannerOptions(use_cache=False, regions=False))
            full = CooperativePlanner(situation, candidates, PlannerOptions(use_cache=False))
            # the fast planner borrows the object paths of the first MAX_OBJECT_PATHS feasible pairs in plan
            # order, and each of those depends only on the ones before it: planning them and the sampled pairs
            # in plan order gives every sampled pair the paths it was labelled with
            reasons = sh.reasons()
            pairs = sh.arrays["pairs"]
            order = sh.plan_order()
            lenders = set(order[sh.arrays["label"][order] == 1][:MAX_OBJECT_PATHS].tolist())
            wanted = set(ks)
            weights = dict(ks)
            for k in order.tolist():
                if not wanted:
                    break
                if k not in wanted and k not in lenders:
                    continue
                i, j = (int(v) for v in pairs[k])
                plan = fast.plan_pair(i, j)
                if k not in wanted:
                    if not plan.feasible:
                        raise SpecError(f"{sh.path.name}: pair ({i}, {j}) was labelled feasible and is not on"
                                        f" re-planning ({plan.reason}): the fast labels do not reproduce")
                    full.plan_pair(i, j)  # the full judge borrows from the same earlier pairs as the fast one
                    continue
                wanted.discard(k)
                row = {"situation": sh.meta["situation"], "object": sh.meta["object"], "table": sh.meta["table"],
                       "i": i, "j": j, "label": reasons[k] or "feasible", "fast": plan.reason or "feasible",
                       "fast_feasible": bool(plan.feasible), "fast_reproduced": plan.reason == reasons[k],
                       "fast_replay_clean": None, "fast_replay_first": "", "weight": weights[k]}
                if plan.feasible:
                    rep = replay_quietly(*as_replayed(situation, plan.chain),
                                         grasp_indices_of(situation, plan.formation.p_object_grasp),
                                         stop_at_first=True)
                    row["fast_replay_clean"] = bool(rep.clean)
                    row["fast_replay_first"] = "" if rep.clean else rep.first.describe().strip()
                lab = label_pair(full, i, j)
                row["full"] = lab.reason or "feasible"
                row["full_feasible"] = bool(lab.feasible)
                rows.append(row)
                if bar is not None:
                    bar.update(1, note=f"{sum(r['fast_feasible'] != r['full_feasible'] for r in rows)} disagree")
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)
    confusion = {f"fast_{a}": {f"full_{b}": sum((r["fast_feasible"] == (a == "feasible"))
                                                and (r["full_feasible"] == (b == "feasible")) for r in rows)
                               for b in ("feasible", "infeasible")} for a in ("feasible", "infeasible")}
    seconds = time.perf_counter() - t0
    result = FidelityResult(rows, confusion, seconds, folder / FIDELITY_NAME)
    doc = {"sample": sample, "seed": seed, "seconds": seconds, "pairs": len(rows),
           "situations": len({r["situation"] for r in rows}), "confusion": confusion, "rates": result.rates(),
           "fast_reasons": dict(Counter(r["fast"] for r in rows)),
           "full_reasons_of_fast_not_proved": dict(Counter(r["full"] for r in rows if r["fast"] == "not_proved")),
           "reproduced": sum(r["fast_reproduced"] for r in rows), "rows": rows}
    atomic_write_bytes(result.path, (json.dumps(doc, indent=1) + "\n").encode())
    return result
