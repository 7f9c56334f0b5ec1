"""Labels per CPU-second of two planner versions on the same seeded pairs: this checkout against an older
commit, run back to back in fresh processes (regions in memory, one process each).

    .venv/bin/python bench/planner_versions.py [--baseline REV] [--task T.yaml] [--pairs 150] [--seed 0]

The baseline is checked out into a temporary git worktree and imported from there (its folders mapped to the
``cograsp`` package, or, for a checkout from before the package had one name, its top-level ``runtime``); both runs
use this checkout's virtual environment. Prints each run's verdict counts and time per verdict, and the ratio.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

RUN = r"""
import collections, importlib, json, logging, os, random, sys, time, types
import pydrake.common  # noqa: F401
logging.getLogger("drake").setLevel(logging.WARNING)
task, n, seed, checkout = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
if os.path.isdir(os.path.join(checkout, "cograsp")):   # cograsp.<part> from the checkout's folders, not the venv's
    package = types.ModuleType("cograsp")
    package.__path__ = [os.path.join(checkout, "cograsp"), checkout]
    sys.modules["cograsp"] = package
    prefix = "cograsp."
else:                                                  # a checkout whose parts were top-level packages
    sys.path.insert(0, checkout)
    prefix = ""
load_task = importlib.import_module(prefix + "runtime.scene.tasks").load_task
planner_module = importlib.import_module(prefix + "runtime.planning.planner")
PLANNER_VERSION, CooperativePlanner = planner_module.PLANNER_VERSION, planner_module.CooperativePlanner
PlannerOptions = planner_module.PlannerOptions
planner = CooperativePlanner(load_task(task).situation, options=PlannerOptions(use_cache=False))
pairs = planner.all_pairs()
random.Random(seed).shuffle(pairs)
wall, cpu = time.perf_counter(), time.process_time()
verdicts = collections.defaultdict(list)
for i, j in pairs[:n]:
    r = planner.plan_pair(i, j)
    verdicts[r.reason or "feasible"].append(r.timings["total"])
print(json.dumps({"version": PLANNER_VERSION, "pairs": min(n, len(pairs)), "wall": time.perf_counter() - wall,
                  "cpu": time.process_time() - cpu, "verdicts": verdicts}))
"""


def run(checkout: Path, task: Path, pairs: int, seed: int) -> dict:
    out = subprocess.run([sys.executable, "-c", RUN, str(task), str(pairs), str(seed), str(checkout)],
                         cwd=tempfile.gettempdir(), env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def show(r: dict) -> None:
    n_feasible = len(r["verdicts"].get("feasible", []))
    print(f"{r['version']}: {r['pairs']} pairs, wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s, "
          f"{r['pairs'] / r['cpu']:.2f} labels per CPU-s, {n_feasible} feasible")
    for k, v in sorted(r["verdicts"].items(), key=lambda kv: -sum(kv[1])):
        v = sorted(v)
        print(f"    {k:22s} {len(v):4d}  median {v[len(v) // 2]:.3f} s  sum {sum(v):.1f} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default="58ec6bd", help="git revision of the baseline planner (default: 58ec6bd,"
                    " cograsp-planner-2)")
    ap.add_argument("--task", type=Path, default=ROOT / "configs/tasks/bench_bar.yaml")
    ap.add_argument("--pairs", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    task = args.task.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
                       check=True, capture_output=True)
        try:
            old = run(base, task, args.pairs, args.seed)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    new = run(ROOT, task, args.pairs, args.seed)
    show(old)
    show(new)
    print(f"labels per CPU-s: {new['pairs'] / new['cpu']:.2f} / {old['pairs'] / old['cpu']:.2f} = "
          f"{(new['pairs'] / new['cpu']) / (old['pairs'] / old['cpu']):.2f}x the baseline")
    return 0


if __name__ == "__main__":
    sys.exit(main())
