"""``cograsp data generate|audit|card|mine``: registered as the entry point ``data =
"cograsp.learning.data.cli:register"``.

Heavy imports (Drake, PyBullet, Dask, matplotlib) happen inside each ``func``.
"""

from __future__ import annotations

import argparse
import os
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="labelled dataset generation, audit and dataset card (paper Sec. IV-A)",
                       description="Generate labelled grasp-pair datasets from a dataset config, audit the labels"
                       " and write a dataset card.")
    data_sub = p.add_subparsers(dest="data_command", metavar="DATA_COMMAND")
    data_sub.required = True

    g = data_sub.add_parser(
        "generate", help="label the situations of a dataset config into a folder of shards",
        description="One shard per situation (candidates, occupancy raster, a label per sampled unordered pair:"
        " feasible = planner + dense re-check + clean twin replay), written atomically; a rerun skips finished"
        " shards. Serial with --workers 0, a Dask LocalCluster on 127.0.0.1 with --workers N (default), or an"
        " existing cluster with --scheduler tcp://HOST:PORT.")
    g.add_argument("dataset", help="DATASET.yaml (configs/datasets/)")
    g.add_argument("--out", required=True, help="dataset folder (created; a rerun into it resumes)")
    g.add_argument("--workers", type=int, default=None,
                   help="local Dask worker processes (default: the CPU count); 0 labels in this process")
    g.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    g.add_argument("--max-pairs", type=int, default=None, metavar="N",
                   help="label a seeded sample of N unordered pairs per situation (the rest stay unlabelled)")
    g.add_argument("--sampling", default="uniform", choices=("uniform", "after-prefilter"),
                   help="uniform: plan a seeded sample of all pairs (default); after-prefilter: label every pair"
                   " the start checks and prefilter prove infeasible (milliseconds each), plan a seeded sample of"
                   " --max-pairs of the rest")
    g.add_argument("--situations", metavar="A:B", help="only situations A..B-1 of the dataset's order")
    g.add_argument("--max-situations", type=int, default=None, metavar="N",
                   help="a seeded subset of at most N of the (selected) situations")
    g.add_argument("--exclude", action="append", default=[], metavar="DIR",
                   help="leave out the situations already labelled in dataset folder DIR (repeatable), before"
                   " the seeded subset: e.g. a second folder for a newer planner or twin with none of DIR's")
    g.add_argument("--seed", type=int, default=0, help="seeds situation subset, pair sample, plan order, split")
    g.add_argument("--split", default="train-val-test", choices=("train-val-test", "novel"),
                   help="70/20/10 by situation, or all situations in the novel-object set (generalisation)")
    g.add_argument("--pair-time-limit", type=float, default=None,
                   help="[s] wall-clock budget per pair (default none: labels then do not depend on machine load)")
    g.add_argument("--regions-time-limit", type=float, default=None,
                   help="[s] wall-clock region growth budget per pair (default none)")
    g.add_argument("--judge", default="full", choices=("fast", "full"),
                   help="full (default): planner with regions and the NLP, then the twin's replay; fast: start"
                        " checks, prefilters, direct routes and the arm check only (unverified pairs: not_proved)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=run_generate)

    a = data_sub.add_parser(
        "audit", help="re-check a sample of the labels: feasible trajectories again, infeasible pairs re-planned",
        description="Feasible sample: the stored trajectory goes through the planner's dense re-check and a"
        " full twin replay again. Infeasible sample: the pair is planned again by a fresh planner with budgets x FACTOR"
        " (region and corridor caps, NLP iterations); a pair"
        " found feasible (and replaying clean) is a false negative of the label. Writes FOLDER/audit.json.")
    a.add_argument("folder", help="a folder of `cograsp data generate` or of `cograsp data mine` (its own labels)")
    a.add_argument("--feasible", type=int, default=20, metavar="N", help="feasible labels to re-check")
    a.add_argument("--infeasible", type=int, default=20, metavar="N",
                   help="infeasible labels with a non-proof reason to re-plan")
    a.add_argument("--proofs", type=int, default=10, metavar="N",
                   help="infeasible labels with a proof reason (start checks, prefilter) to re-plan")
    a.add_argument("--factor", type=float, default=4.0, help="budget multiplier for the re-plan (default 4)")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--judge", choices=("full",), default=None,
                   help="full: the fidelity audit of a fast-judge folder (the full judge re-labels --sample pairs"
                        " past the prefilter; a confusion matrix in FOLDER/fidelity.json and the card)")
    a.add_argument("--sample", type=int, default=1000, metavar="N",
                   help="--judge full: pairs to re-label, spread evenly over the situations (default 1000)")
    a.set_defaults(func=run_audit)

    c = data_sub.add_parser("card", help="write the dataset card (markdown and plots)",
                            description="Situations, m distribution, feasible fraction per situation, situations"
                            " with no feasible pair, per table and per object, generation time, audit, sampling.")
    c.add_argument("folder")
    c.add_argument("--out", help="card path (default FOLDER/card.md); plots go to a folder beside it")
    c.add_argument("--cores", type=int, default=64, help="cluster size for the extrapolated time (default 64)")
    c.add_argument("--note", help="a paragraph under the title: why the set was subsampled, what it is for")
    c.set_defaults(func=run_card)

    mn = data_sub.add_parser(
        "mine", help="plan the pairs a CE model ranks highest among a dataset's unlabelled ones (hard pairs)",
        description="For each situation of --data in --splits: the --top pairs the model ranks highest among the"
        " pairs the folder left unlabelled (past the start checks), planned and replayed as `generate` labels a"
        " pair. Writes an overlay folder that `cograsp train --data OUT` reads as --data with these labels added"
        " (the same splits); a rerun into it resumes.")
    mn.add_argument("model", help="exported CE model (.onnx) whose ranking picks the pairs")
    mn.add_argument("--data", required=True, help="base dataset folder (made by `cograsp data generate`)")
    mn.add_argument("--out", required=True, help="mined folder (created; a rerun into it resumes)")
    mn.add_argument("--top", type=int, default=20, help="pairs planned per situation (default 20, the mission's k)")
    mn.add_argument("--splits", nargs="+", default=["train"], metavar="SPLIT",
                    help="which of the base index's splits to mine (train, val, test, novel; default train: the"
                    " validation and test splits stay as the base labelled them, so model choice and reports"
                    " compare with models trained on the base)")
    mn.add_argument("--workers", type=int, default=None,
                    help="local Dask worker processes (default: the CPU count); 0 mines in this process")
    mn.add_argument("--max-situations", type=int, default=None, metavar="N",
                    help="only the first N selected situations (in the base index's order)")
    mn.add_argument("--quiet", action="store_true", help="no progress bar")
    mn.set_defaults(func=run_mine)


def _spec(args: argparse.Namespace):
    from cograsp.learning.data.spec import GenerationSpec, SpecError, parse_range
    from cograsp.runtime.scene.datasets import load_dataset

    if args.workers is None:
        args.workers = os.cpu_count() or 1
    if args.workers < 0:
        raise SpecError(f"--workers {args.workers}: must be 0 (serial) or more")
    if args.max_pairs is not None and args.max_pairs < 1:
        raise SpecError(f"--max-pairs {args.max_pairs}: must be at least 1")
    if args.max_situations is not None and args.max_situations < 1:
        raise SpecError(f"--max-situations {args.max_situations}: must be at least 1")
    n = len(load_dataset(args.dataset))
    spec = GenerationSpec(args.dataset, seed=args.seed, max_pairs=args.max_pairs, sampling=args.sampling,
                          situations=parse_range(args.situations, n) if args.situations else None,
                          max_situations=args.max_situations, split=args.split,
                          exclude=tuple(str(d) for d in args.exclude), judge=args.judge)
    spec = spec._replace(pair_time_limit=args.pair_time_limit, regions_time_limit=args.regions_time_limit)
    return spec


def run_generate(args: argparse.Namespace) -> int:
    from cograsp.learning.data.generate import generate

    spec = _spec(args)
    try:
        report = generate(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished shards stay in {args.out}; the same command resumes", file=sys.stderr)
        return 130
    rows = report.index.rows
    feasible = sum(r["feasible"] for r in rows)
    labelled = sum(r["labelled"] for r in rows)
    print(f"{args.out}: {report.generated} situations labelled now ({report.pairs} pairs, {report.seconds:.1f} s),"
          f" {report.skipped} already there; {len(rows)} shards, {labelled} labels, {feasible} feasible")
    for name, why in report.failed:
        print(f"  failed: {name}: {why}")
    for bad in report.index.bad:
        print(f"  bad shard: {bad}")
    return 1 if report.failed or report.index.bad else 0


def run_mine(args: argparse.Namespace) -> int:
    from cograsp.learning.data.mine import mine
    from cograsp.learning.data.spec import SpecError

    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    if workers < 0:
        raise SpecError(f"--workers {workers}: must be 0 (in this process) or more")
    try:
        report = mine(args.model, args.data, args.out, top=args.top, splits=tuple(args.splits), workers=workers,
                      max_situations=args.max_situations, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished shards stay in {args.out}; the same command resumes", file=sys.stderr)
        return 130
    print(f"{args.out}: {report.mined} situations mined now ({report.pairs} pairs planned, {report.feasible}"
          f" feasible, {report.seconds:.1f} s), {report.skipped} already there")
    for name, why in report.failed:
        print(f"  failed: {name}: {why}")
    return 1 if report.failed else 0


def run_audit(args: argparse.Namespace) -> int:
    from cograsp.learning.data.audit import audit

    if args.judge == "full":
        from cograsp.learning.data.fidelity import fidelity_audit
        from cograsp.learning.data.spec import SpecError

        if args.sample < 1:
            raise SpecError(f"--sample {args.sample}: must be at least 1")
        fid = fidelity_audit(args.folder, sample=args.sample, seed=args.seed)
        print(fid.summary())
        return 0

    result = audit(args.folder, n_feasible=args.feasible, n_infeasible=args.infeasible, n_proofs=args.proofs,
                   factor=args.factor,
                   seed=args.seed)
    print(result.summary())
    return 0 if result.feasible_failed == 0 else 1


def run_card(args: argparse.Namespace) -> int:
    from cograsp.learning.data.card import write_card

    path, bad = write_card(args.folder, args.out, cores=args.cores, note=args.note)
    print(f"wrote {path}")
    for e in bad:
        print(f"  bad shard (not read as data): {e}")
    return 1 if bad else 0
