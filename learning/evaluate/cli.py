"""``cograsp evaluate runs/NAME --data DIR [--novel DIR] [--out DIR]``: paper Tables II-IV, Figs. 8-9."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="evaluate a trained CE model: top-k success, baselines, classification metrics, figures",
        description="Uses the test split recorded in the checkpoint (situations of --data), and every situation of"
        " --novel (novel objects, Table IV). Writes OUT/report.md, OUT/metrics.json (every figure as a fraction)"
        " and PNG figures (default: the run folder).",
    )
    p.add_argument("run", help="run folder (holds checkpoint.pt) or a checkpoint file")
    p.add_argument("--data", required=True, nargs="+", metavar="DIR",
                   help="the folder(s) of shards the model was trained on, in the same order")
    p.add_argument("--novel", help="shards of novel objects (generalisation)")
    p.add_argument("--out", help="report folder (default: the run folder)")
    p.add_argument("--labels-only", action="store_true",
                   help="count ranked pairs without a label as infeasible instead of planning and replaying them")
    p.add_argument("--per-grasp-pair", type=int, default=1, metavar="N",
                   help="the model's list takes at most N pairs on the same two grasp points before every other two"
                   " had theirs (default 1; 0: the plain score order; the plain order is reported beside it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cograsp.learning.evaluate.evaluator import evaluate_run
    from cograsp.runtime.errors import CograspError

    if args.per_grasp_pair < 0:
        raise CograspError(f"--per-grasp-pair must be 0 (plain score order) or more, got {args.per_grasp_pair}")

    ckpt = Path(args.run)
    if ckpt.is_dir():
        ckpt = ckpt / "checkpoint.pt"
    out = Path(args.out) if args.out else ckpt.parent
    command = "cograsp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[0].endswith("cograsp") else (
        f"cograsp evaluate {args.run} --data {' '.join(args.data)}" + (f" --novel {args.novel}" if args.novel else "")
        + (f" --out {args.out}" if args.out else ""))
    path, summary = evaluate_run(ckpt, args.data, args.novel, out, command=command, verify=not args.labels_only,
                                 per_grasp_pair=args.per_grasp_pair or None)
    print(summary)
    print(f"wrote {path}")
    return 0
