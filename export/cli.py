"""``cograsp export runs/NAME/checkpoint.pt --out models/NAME.onnx``: ONNX for the torch-free ranker."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a CE checkpoint to ONNX (verified against torch before it is written)",
        description="Writes an ONNX model (opset 17, dynamic m) with the metadata the onboard ranker checks."
        " Verifies onnxruntime against torch on random inputs and on real situations (the tasks and datasets"
        " given with --check, default configs/tasks/default.yaml and 12 situations of configs/datasets/"
        "training.yaml); on any difference above 1e-5 or another top-k order it fails and writes nothing.",
    )
    p.add_argument("checkpoint", help="runs/NAME/checkpoint.pt")
    p.add_argument("--out", required=True, help="models/NAME.onnx")
    p.add_argument("--check", nargs="*", default=None, help="TASK.yaml or DATASET.yaml files for the real checks")
    p.add_argument("--affinity-in-numpy", action="store_true",
                   help="leave the m x m affinity product to the ranker's numpy (default: computed in the graph)")
    p.add_argument("--training-graph", action="store_true",
                   help="export the training model's ops as they are (default: the fused inference graph of"
                   " export/fused_graph.py, the same function in fewer ops)")
    p.set_defaults(func=run)


def real_situations(paths: list[str], per_dataset: int = 12):
    import itertools

    from cograsp.runtime.config.reader import load_yaml
    from cograsp.runtime.ranking.sample import sample_from_situation
    from cograsp.runtime.scene.datasets import parse_dataset
    from cograsp.runtime.scene.tasks import parse_task

    out = []
    for path in paths:
        data = load_yaml(path)
        if "yaws" in data:
            sits = list(parse_dataset(data, path).situations())
            step = max(1, len(sits) // per_dataset)
            out += [sample_from_situation(s) for s in itertools.islice(sits, 0, None, step)][:per_dataset]
        else:
            out.append(sample_from_situation(parse_task(data, path).situation))
    return [s for s in out if s.m >= 2]


def run(args: argparse.Namespace) -> int:
    from cograsp.export.onnx_export import export_checkpoint

    checks = args.check if args.check is not None else ["configs/tasks/default.yaml", "configs/datasets/training.yaml"]
    r = export_checkpoint(args.checkpoint, args.out, real_situations(checks),
                          affinity_in_graph=not args.affinity_in_numpy, fused=not args.training_graph)
    print(f"wrote {r.path} ({r.bytes / 1e6:.2f} MB); {r.checks} parity checks, max |A_onnx - A_torch| ="
          f" {r.max_abs_diff:.2e}")
    return 0
