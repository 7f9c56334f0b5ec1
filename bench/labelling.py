"""What complete labels cost: every pair of a situation by the fast judge, against the full judge's
``after-prefilter`` labelling scaled to every pair past the prefilter, on the same situations in the same run.

Per situation (a seeded sample of the dataset's, in this process, one core):
- **fast**: ``label_situation`` with ``judge="fast"`` on every unordered pair: its CPU seconds (the shard's
  ``meta.run.cpu_seconds``);
- **baseline**: the full judge (regions, NLP, twin replay) with ``sampling="after-prefilter"`` on ``--planned``
  pairs past the prefilter: the prefilter pass over every pair plus the CPU seconds per planned pair times the
  pairs past the prefilter, i.e. what complete labels would cost the full judge.

The ratio is baseline / fast. CPU seconds are this process's (``time.process_time``), so another job on the
machine slows the wall clock, not the figures, much.

    .venv/bin/python bench/labelling.py [--dataset configs/datasets/training.yaml] [--situations 3] [--planned 10]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=str(ROOT / "configs/datasets/training.yaml"))
    ap.add_argument("--situations", type=int, default=3, help="seeded sample of the dataset's situations")
    ap.add_argument("--planned", type=int, default=10, help="baseline: pairs past the prefilter planned in full")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from cograsp.learning.data.label import SituationJob, label_situation
    from cograsp.learning.data.spec import GenerationSpec
    from cograsp.runtime.scene.datasets import load_dataset

    situations = list(load_dataset(args.dataset).situations())
    rng = np.random.default_rng([args.seed, 11])
    picked = sorted(int(k) for k in rng.choice(len(situations), args.situations, replace=False))
    fast_spec = GenerationSpec(args.dataset, judge="fast")
    base_spec = GenerationSpec(args.dataset, judge="full", sampling="after-prefilter", max_pairs=args.planned)
    rows = []
    print(f"{'situation':<44} {'m':>4} {'pairs':>6} {'past pf':>7} {'fast CPU-s':>10} {'feasible':>8}"
          f" {'full/pair':>9} {'full est.':>9} {'ratio':>6}")
    for k in picked:
        s = situations[k]
        meta_f, arr_f = label_situation(SituationJob(k, s, fast_spec, "bench", "bench"))
        t0 = time.process_time()
        meta_b, arr_b = label_situation(SituationJob(k, s, base_spec, "bench", "bench"))
        base_cpu = time.process_time() - t0
        names = meta_b["timing_names"]
        proven = arr_b["stratum"] == 0
        prefilter_cpu = float(arr_b["timings"][proven, names.index("total")].sum())
        planned = int((~proven).sum())
        past = int(meta_b["sampling"]["strata"][1]["total"])
        per_pair = (base_cpu - prefilter_cpu) / max(planned, 1)
        estimate = prefilter_cpu + per_pair * past
        fast_cpu = float(meta_f["run"]["cpu_seconds"])
        row = {"situation": s.name, "m": meta_f["m"], "pairs": len(arr_f["label"]), "past": past,
               "fast": fast_cpu, "feasible": int((arr_f["label"] == 1).sum()), "per_pair": per_pair,
               "estimate": estimate, "ratio": estimate / fast_cpu}
        rows.append(row)
        print(f"{s.name:<44} {row['m']:>4} {row['pairs']:>6} {past:>7} {fast_cpu:>10.1f} {row['feasible']:>8}"
              f" {per_pair:>9.2f} {estimate:>9.0f} {row['ratio']:>5.1f}x", flush=True)
    med = statistics.median(r["fast"] for r in rows)
    print(f"median fast CPU-s per situation: {med:.1f}; median ratio (full judge, every pair past the prefilter,"
          f" over the fast judge): {statistics.median(r['ratio'] for r in rows):.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
