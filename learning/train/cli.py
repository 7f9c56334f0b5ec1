"""``cograsp train CONFIG --data DIR [DIR ...] --out runs/NAME``: train the CE model on situation shards."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train the CE model (paper eq. 5) on situation shards",
        description="Train on the shards (*.npz, one situation each) in --data (one or more folders, each split"
        " by situation as its index says; a situation may be in one folder only); writes"
        " runs/NAME/last.pt every epoch and runs/NAME/checkpoint.pt (best validation loss, F1 threshold).",
    )
    p.add_argument("config", help="configs/model/NAME.yaml")
    p.add_argument("--data", required=True, nargs="+", metavar="DIR", help="folder(s) of situation shards")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--epochs", type=int, default=None, help="override the config's epochs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cograsp.learning.model.config import load_experiment
    from cograsp.learning.train.samples_io import load_datasets
    from cograsp.learning.train.trainer import train

    cfg = load_experiment(args.config)
    samples, dataset_id = load_datasets(args.data)
    print(f"{len(samples)} situations from {' '.join(args.data)} (dataset {dataset_id}), config {cfg.name}")
    r = train(cfg, samples, dataset_id, args.out, resume=args.resume, epochs=args.epochs)
    print(f"{r.epochs} epochs in {r.seconds:.0f} s; best validation loss {r.best_validation_loss:.4f} at epoch"
          f" {r.best_epoch}; F1 threshold {r.f1_threshold:.3f}; wrote {r.checkpoint}")
    return 0
