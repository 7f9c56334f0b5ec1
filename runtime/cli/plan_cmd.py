"""``cograsp plan``: plan one grasp pair (with a picture) or every pair of a task (with a summary)."""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.drake_log import quiet_drake


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the cooperative transport of grasp pairs (paper App. B)",
        description="--pair I J: plan candidates I (robot 1) and J (robot 2), print the verdict and the time of each"
        " stage, and draw the object and footprints along the path (--out). --all-pairs: every unordered pair,"
        " with a progress bar and a summary (--max-pairs N plans a seeded random subset). --first-feasible K: the"
        " geometric baseline order (widest grasp separation first) until a pair is feasible.",
    )
    p.add_argument("task", help="TASK.yaml")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--pair", nargs=2, type=int, metavar=("I", "J"))
    which.add_argument("--all-pairs", action="store_true")
    which.add_argument("--first-feasible", type=int, metavar="K",
                       help="plan pairs in order of grasp separation (widest first) until one is feasible, at most K")
    p.add_argument("--out", help="--pair: picture (.png); --all-pairs: results (.json)")
    p.add_argument("--max-pairs", type=int, default=None, help="--all-pairs: plan at most N pairs (seeded sample)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--judge", default="full", choices=("fast", "full"),
                   help="full (default): regions and the NLP after the direct routes; fast: the start checks,"
                        " prefilters, direct routes and the arm check only (a pair they cannot verify: not_proved)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import logging

    from cograsp.runtime.planning.planner import PLANNER_VERSION, CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task

    verbose = logging.getLogger().level <= logging.DEBUG
    quiet_drake(verbose)

    from cograsp.runtime.planning.planner import PlannerOptions

    situation = load_task(args.task).situation
    planner = CooperativePlanner(situation, options=PlannerOptions(regions=args.judge == "full"))
    if args.first_feasible is not None:
        from cograsp.runtime.grasping.heuristics import pairs_by_grasp_separation
        from cograsp.runtime.planning.formation import check_start

        tried = 0
        result = None
        for i, j in pairs_by_grasp_separation(planner.candidates):
            if not check_start(situation, planner.candidates, i, j).ok:
                continue
            tried += 1
            result = planner.plan_pair(int(i), int(j))
            print(f"  try {tried}: pair ({i}, {j}) {'feasible' if result.feasible else result.reason}"
                  f" ({result.timings['total']:.2f} s)")
            if result.feasible or tried >= args.first_feasible:
                break
        if result is None:
            print(f"{situation.name}: no pair passes the start checks")
            return 1
        return _report(situation, result, args.out)
    if args.pair:
        i, j = args.pair
        return _report(situation, planner.plan_pair(i, j), args.out)

    from cograsp.runtime.progress import Progress

    pairs = planner.all_pairs()
    if args.max_pairs is not None and args.max_pairs < len(pairs):
        rng = np.random.default_rng(args.seed)
        pairs = [pairs[k] for k in sorted(rng.choice(len(pairs), args.max_pairs, replace=False))]
    reasons: Counter[str] = Counter()
    rows = []
    cpu0 = time.process_time()
    with Progress(len(pairs), "pairs") as bar:
        for result in planner.plan_pairs(pairs):
            reasons[result.reason or "feasible"] += 1
            rows.append({"i": result.i, "j": result.j, "feasible": result.feasible, "reason": result.reason,
                         "timings": result.timings})
            bar.update(1, note=f"{reasons['feasible']} feasible")
    total = sum(r["timings"]["total"] for r in rows)
    cpu = time.process_time() - cpu0
    print(f"{situation.name}: {len(rows)} pairs of m = {planner.candidates.m}, {reasons['feasible']} feasible,"
          f" {total:.1f} s planning, {cpu:.1f} CPU-s ({len(rows) / max(total, 1e-9):.1f} labels/s, judge"
          f" {args.judge})")
    for reason, n in reasons.most_common():
        print(f"  {reason:<26} {n:>6}")
    if args.out:
        payload = {"situation": situation.name, "m": planner.candidates.m, "judge": args.judge,
                   "planner_version": PLANNER_VERSION, "cpu_seconds": cpu, "pairs": rows}
        print(f"wrote {atomic_write_bytes(args.out, json.dumps(payload, indent=1).encode())}")
    return 0


def _report(situation, result, out) -> int:
    verdict = "feasible" if result.feasible else f"infeasible: {result.reason}"
    print(f"{situation.name}: pair ({result.i}, {result.j}) {verdict}. {result.detail}")
    print("  " + ", ".join(f"{k} {v:.3f} s" for k, v in result.timings.items()))
    if out:
        from cograsp.runtime.viz.scene_plot import save_figure
        from cograsp.runtime.viz.trajectory_plot import trajectory_figure

        print(f"wrote {save_figure(trajectory_figure(situation, result), out)}")
    return 0 if result.feasible else 1
