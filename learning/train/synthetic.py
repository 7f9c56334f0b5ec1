"""Synthetic pair labels from a known geometric rule, on real situations and candidates (for tests, development
and the interim shipped model; never mistaken for planner labels: every shard's meta says ``labels: synthetic``).

Rule (``RULE``): an unordered pair (i, j) is feasible iff
  1. the grasp points differ and lie at least ``SEPARATION`` x the object's widest grasp-point separation apart,
  2. the bases stand at least ``BASE_DISTANCE`` apart, and
  3. the grasp axis p_g_j - p_g_i makes at most ``AXIS_ANGLE`` with the direction from the object to the goal
     (the robots carry it lengthwise, one ahead of the other).

    python -m cograsp.learning.train.synthetic configs/datasets/training.yaml --out data/synthetic/training
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from cograsp.runtime.ranking.sample import LABEL_UNKNOWN, SituationSample, sample_from_situation

SEPARATION = 0.6
BASE_DISTANCE = 1.0  # [m]
AXIS_ANGLE = math.radians(45.0)
RULE = (f"synthetic: grasp separation >= {SEPARATION} x widest, bases >= {BASE_DISTANCE} m apart, grasp axis within"
        f" {math.degrees(AXIS_ANGLE):.0f} deg of the goal direction")


def rule_labels(configs: np.ndarray, p_world_vertices: np.ndarray, p_world_goal: np.ndarray) -> np.ndarray:
    """(m, m) int8 labels of the synthetic rule (diagonal -1)."""
    G = np.asarray(configs, dtype=float)
    grasp, base = G[:, 2:], G[:, :2]
    dg = grasp[None, :, :] - grasp[:, None, :]
    sep = np.linalg.norm(dg, axis=-1)
    widest = sep.max() if sep.size else 0.0
    bases = np.linalg.norm(base[None, :, :] - base[:, None, :], axis=-1)
    to_goal = np.asarray(p_world_goal, float) - np.asarray(p_world_vertices, float).mean(axis=0)
    to_goal = to_goal / max(np.linalg.norm(to_goal), 1e-9)
    cos = np.abs(dg @ to_goal) / np.maximum(sep, 1e-9)
    ok = (sep > 1e-6) & (sep >= SEPARATION * widest) & (bases >= BASE_DISTANCE) & (cos >= math.cos(AXIS_ANGLE))
    labels = ok.astype(np.int8)
    np.fill_diagonal(labels, LABEL_UNKNOWN)
    return labels


def synthetic_samples(situations) -> list[SituationSample]:
    """A labelled sample per situation, labels from :func:`rule_labels`."""
    out = []
    for sit in situations:
        s = sample_from_situation(sit)
        labels = rule_labels(s.configs, s.p_world_vertices, s.p_world_goal)
        meta = dict(s.meta, labels="synthetic", rule=RULE)
        out.append(SituationSample(s.raster, s.p_world_vertices, s.configs, s.p_world_goal, labels, meta))
    return out


def main(argv: list[str] | None = None) -> int:
    from cograsp.learning.train.samples_io import write_sample
    from cograsp.runtime.progress import Progress
    from cograsp.runtime.scene.datasets import load_dataset

    p = argparse.ArgumentParser(description="write synthetic-label shards for the situations of a dataset config")
    p.add_argument("dataset", help="DATASET.yaml")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    ds = load_dataset(args.dataset)
    out = Path(args.out)
    with Progress(len(ds), "situations") as bar:
        for k, sit in enumerate(ds.situations()):
            s = synthetic_samples([sit])[0]
            write_sample(out / f"{k:05d}_{s.meta['hash']}.npz", s)
            bar.update(1)
    print(f"wrote {len(ds)} shards to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
