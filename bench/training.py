"""Training time of the CE model on the shipped data (the goal: full training in <= 60 min on 2 CPU cores).

Loads the dataset folder(s) as ``cograsp train`` does (timed apart: rebuilding each situation and its candidates),
then, in the same run:

- baseline: ``--baseline-epochs`` epochs with torch on 2 threads instead of the config's (``threads: 1``);
- the full training with the config (its epochs, or ``--epochs``), into ``--out``: the run ``cograsp export``
  and ``cograsp evaluate`` take, so the bench's run can be the shipped model's.

Prints seconds per epoch of both, their ratio, the full run's epochs and seconds (data loading included and apart)
and its ratio to the goal's 3600 s.

    .venv/bin/python bench/training.py configs/model/small_data.yaml \\
        --data data/training_planner7 data/training_planner7_r4 --out runs/ce_planner7_r4
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

GOAL_SECONDS = 3600.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", help="configs/model/NAME.yaml")
    parser.add_argument("--data", nargs="+", required=True, metavar="DIR", help="dataset folder(s), as for train")
    parser.add_argument("--out", required=True, help="run folder of the full training")
    parser.add_argument("--epochs", type=int, default=None, help="override the config's epochs")
    parser.add_argument("--baseline-epochs", type=int, default=2, help="epochs of the 2-thread baseline (0: none)")
    parser.add_argument("--json", help="write the figures here too")
    args = parser.parse_args()

    from cograsp.learning.model.config import load_experiment
    from cograsp.learning.train.samples_io import load_datasets
    from cograsp.learning.train.trainer import train

    cfg = load_experiment(args.config)
    t0 = time.perf_counter()
    samples, dataset_id = load_datasets(args.data)
    load_s = time.perf_counter() - t0
    print(f"{len(samples)} situations from {' '.join(args.data)} (dataset {dataset_id}) loaded in {load_s:.1f} s")

    figures = {"config": str(args.config), "data": args.data, "dataset_id": dataset_id, "situations": len(samples),
               "load_seconds": load_s}
    if args.baseline_epochs > 0:
        two = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, threads=2))
        with tempfile.TemporaryDirectory() as tmp:
            b = train(two, samples, dataset_id, tmp, epochs=args.baseline_epochs, quiet=True)
        figures["baseline_threads"] = 2
        figures["baseline_seconds_per_epoch"] = b.seconds / b.epochs
        print(f"baseline, torch on 2 threads: {b.epochs} epochs in {b.seconds:.1f} s"
              f" ({b.seconds / b.epochs:.1f} s/epoch)")

    r = train(cfg, samples, dataset_id, args.out, epochs=args.epochs)
    per_epoch = r.seconds / r.epochs
    total = r.seconds + load_s
    figures.update(epochs=r.epochs, best_epoch=r.best_epoch, train_seconds=r.seconds, seconds_per_epoch=per_epoch,
                   threads=cfg.train.threads, total_seconds=total, goal_seconds=GOAL_SECONDS,
                   ratio_to_goal=total / GOAL_SECONDS, checkpoint=str(r.checkpoint))
    print(f"full training, torch on {cfg.train.threads} thread(s): {r.epochs} epochs in {r.seconds:.0f} s"
          f" ({per_epoch:.1f} s/epoch), best epoch {r.best_epoch}; wrote {r.checkpoint}")
    if "baseline_seconds_per_epoch" in figures:
        ratio = figures["baseline_seconds_per_epoch"] / per_epoch
        figures["baseline_ratio"] = ratio
        print(f"seconds per epoch, 2 threads / {cfg.train.threads}: {ratio:.2f}")
    print(f"data loading + training: {total:.0f} s = {total / GOAL_SECONDS:.2f} of the goal's {GOAL_SECONDS:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
