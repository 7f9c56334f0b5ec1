"""``cograsp candidates``: the grasp configuration set of a task (paper App. A), or m statistics of a dataset."""

from __future__ import annotations

import argparse
import io
import json
from collections import defaultdict

import numpy as np

from cograsp.runtime.config.reader import atomic_write_bytes, load_yaml


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "candidates",
        help="grasp configuration candidates of a task (.npz), or m statistics of a dataset",
        description="TASK.yaml: write configs (m, 4) = (x_r, y_r, x_g, y_g) [m], grasp_index (m,), sample_index (m,)"
        " to an .npz. DATASET.yaml: print the range of m per scene and object.",
    )
    p.add_argument("path", help="TASK.yaml or DATASET.yaml")
    p.add_argument("--out", help="output .npz (tasks)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.scene.datasets import parse_dataset
    from cograsp.runtime.scene.tasks import parse_task

    data = load_yaml(args.path)
    if "yaws" in data:
        return _dataset_summary(parse_dataset(data, args.path), sample_grasp_candidates)
    situation = parse_task(data, args.path).situation
    cands = sample_grasp_candidates(situation)
    print(f"{situation.name}: m = {cands.m} candidates from {len(situation.object.grasp_points)} grasp points x"
          f" {situation.robots.arm.samples} samples; rejected: "
          + ", ".join(f"{k} {v}" for k, v in cands.rejected.items()))
    if args.out:
        buf = io.BytesIO()
        meta = {"situation": situation.name, "situation_hash": situation.content_hash(), "rejected": cands.rejected}
        np.savez_compressed(buf, configs=cands.configs, grasp_index=cands.grasp_index,
                            sample_index=cands.sample_index, meta=np.array(json.dumps(meta)))
        print(f"wrote {atomic_write_bytes(args.out, buf.getvalue())}")
    return 0


def _dataset_summary(dataset, sample) -> int:
    ms: dict[tuple[str, str], list[int]] = defaultdict(list)
    for situation in dataset.situations():
        ms[(situation.scene.name, situation.object.name)].append(sample(situation).m)
    print(f"dataset {dataset.name}: {sum(len(v) for v in ms.values())} situations")
    print(f"{'scene':<16} {'object':<18} {'n':>4} {'m min':>6} {'median':>6} {'max':>6}")
    for (scene, obj), v in ms.items():
        print(f"{scene:<16} {obj:<18} {len(v):>4} {min(v):>6} {int(np.median(v)):>6} {max(v):>6}")
    every = [m for v in ms.values() for m in v]
    print(f"{'all':<16} {'':<18} {len(every):>4} {min(every):>6} {int(np.median(every)):>6} {max(every):>6}")
    return 0
