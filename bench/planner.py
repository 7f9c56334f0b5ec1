"""Planner benchmark and audits: prefilter speed and soundness, NLP times, labels per second, false negatives.

For each task (default: a training bar situation and an L-panel in a training scene, m around 100) it plans a seeded
sample of the unordered pairs and prints:

* prefilter: median time per pair (the situation's grid built beforehand, its build time shown apart) and the share
  of the infeasible verdicts it (with the start checks) rejects at once;
* audit of the prefilter: every pair it rejects (or a seeded sample of ``--prefilter-audit``) is planned anyway along
  the object paths of verified trajectories of the same situation (rigid chain, SNOPT, IPOPT); any success would
  prove it unsound;
* NLP: median seconds to a verified trajectory and to an infeasible verdict, over the pairs that reached it;
* labels per second over the sample with ``--workers`` processes, and the ratio against the baseline measured in
  the same run: the same pairs with the rigid corridor switched off (corridor -> regions -> NLP for every pair);
* false-negative audit: ``--audit`` pairs called infeasible get 3 starts (their own corridor and two borrowed object
  paths) x 2 solvers with generous limits; the share found feasible (goal <= 2 %).

    .venv/bin/python bench/planner.py [--tasks T.yaml ...] [--pairs 300 (0: all)] [--baseline-pairs 60]
                                      [--workers 2] [--audit 200] [--prefilter-audit 200] [--seed 0]
                                      [--out out/bench/planner.json]

Every run uses fresh region caches in a temporary folder, so the figures include growing the regions.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

DEFAULT_TASKS = ("configs/tasks/bench_bar.yaml", "configs/tasks/bench_l_panel.yaml")
START_CHECKS = ("same_grasp_point", "bases_overlap", "bases_too_close")
NLP_VERDICTS = ("nlp_infeasible", "recheck_failed", "time_limit")

_PLANNERS: dict = {}


def _planner(task: str, direct: bool, generous: bool = False):
    """One planner per (task, variant) per worker process."""
    key = (task, direct, generous)
    if key not in _PLANNERS:

        from cograsp.runtime.drake_log import quiet_drake

        quiet_drake()
        from cograsp.runtime.planning.planner import CooperativePlanner, PlannerOptions
        from cograsp.runtime.scene.tasks import load_task

        options = PlannerOptions(direct=direct)
        if generous:
            options = options._replace(pair_time_limit=60.0, regions_time_limit=30.0,
                                       nlp=options.nlp._replace(time_limit=10.0, major_iterations=300,
                                                                minor_iterations=20000, stop_when_hopeless=False))
        _PLANNERS[key] = CooperativePlanner(load_task(ROOT / task).situation, options=options)
    return _PLANNERS[key]


def _summary(r) -> dict:
    out = {"i": r.i, "j": r.j, "feasible": r.feasible, "reason": r.reason, "detail": r.detail,
           "timings": r.timings, "attempts": r.attempts}
    if r.feasible:
        _, q, _, _ = r.chain.sample(6)
        keep = np.r_[True, np.any(np.abs(np.diff(q[:, 4:7], axis=0)) > 1e-9, axis=1)]
        out["object_path"] = q[keep, 4:7].tolist()
    return out


def plan_chunk(task: str, pairs: list[tuple[int, int]], direct: bool) -> list[dict]:
    planner = _planner(task, direct)
    return [_summary(planner.plan_pair(i, j)) for i, j in pairs]


def audit_chunk(task: str, pairs: list[tuple[int, int]], paths: list[list[list[float]]]) -> list[dict]:
    """Each pair: its own corridor with SNOPT then IPOPT (if the prefilter passes), then each borrowed object path
    with the rigid chain, SNOPT and IPOPT, generous limits; stops at the first verified trajectory."""
    planner = _planner(task, True, generous=True)
    out = []
    for i, j in pairs:
        tries, found = 0, None
        formation, pre = planner.prefilter(i, j, want_path=True)
        if pre.possible:
            corridor = planner.relaxer.relax(formation, pre.warm_path)
            tries += 1
            r = planner.plan_along(i, j, corridor[:, 4:7])
            found = r if r.feasible else None
        for path in paths:
            if found is not None:
                break
            tries += 1
            r = planner.plan_along(i, j, np.asarray(path))
            found = r if r.feasible else None
        out.append({"i": i, "j": j, "starts": tries, "found": found is not None,
                    "detail": found.detail if found is not None else ""})
    return out


def _chunks(items: list, n: int) -> list[list]:
    return [items[k::n] for k in range(n) if items[k::n]]


def _pool(workers: int, cache: Path) -> ProcessPoolExecutor:
    os.environ["COGRASP_CACHE"] = str(cache)   # inherited by the spawned workers
    # one BLAS thread per worker, as dataset generation's Dask workers run (its nanny sets the same variables):
    # with a worker per core, more threads only contend
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))


def _run(pool: ProcessPoolExecutor, fn, task: str, items: list, workers: int, *args) -> tuple[list[dict], float]:
    t = time.perf_counter()
    # small interleaved chunks keep both workers busy to the end
    parts = _chunks(items, max(workers, len(items) // 10 or 1))
    results = [r for part in pool.map(fn, [task] * len(parts), parts, *[[a] * len(parts) for a in args])
               for r in part]
    return results, time.perf_counter() - t


def _median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def bench_task(task: str, args, tmp: Path) -> dict:
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task

    situation = load_task(ROOT / task).situation
    planner = CooperativePlanner(situation)
    all_pairs = planner.all_pairs()
    pairs = list(all_pairs)
    random.Random(args.seed).shuffle(pairs)
    pairs = pairs[: args.pairs or None]
    m = planner.candidates.m
    print(f"\n== {task}: m = {m}, {len(all_pairs)} unordered pairs, sample of {len(pairs)} (seed {args.seed})")

    # prefilter alone, in this process
    t = time.perf_counter()
    _ = planner.grid.object_possible
    grid_build = time.perf_counter() - t
    pre_times, pre_verdict = [], {}
    for i, j in pairs:
        t = time.perf_counter()
        _, pre = planner.prefilter(i, j, want_path=False)
        pre_times.append(time.perf_counter() - t)
        pre_verdict[(i, j)] = pre.reason
    passed = [pre_times[k] for k, p in enumerate(pairs) if pre_verdict[p] not in START_CHECKS]

    # candidate: the shipped planner, --workers processes, fresh cache
    with _pool(args.workers, tmp / f"cache-{Path(task).stem}-shipped") as pool:
        results, wall = _run(pool, plan_chunk, task, pairs, args.workers, True)
    by_pair = {(r["i"], r["j"]): r for r in results}
    # candidate and baseline on the same first pairs, one process each, fresh caches: the speed ratio
    head = pairs[: args.baseline_pairs]
    with _pool(1, tmp / f"cache-{Path(task).stem}-head") as pool:
        head_shipped, wall_head = _run(pool, plan_chunk, task, head, 1, True)
    with _pool(1, tmp / f"cache-{Path(task).stem}-baseline") as pool:
        head_baseline, wall_base = _run(pool, plan_chunk, task, head, 1, False)

    verdicts: dict[str, int] = {}
    for r in results:
        verdicts[r["reason"] or "feasible"] = verdicts.get(r["reason"] or "feasible", 0) + 1
    infeasible = [r for r in results if not r["feasible"]]
    rejected_at_once = [r for r in infeasible if r["reason"] in START_CHECKS + ("no_corridor",
                                                                               "goal_yaw_outside_window")]
    nlp_feasible = [r["timings"]["nlp"] for r in results if r["feasible"] and r["attempts"] > 0]
    nlp_infeasible = [r["timings"].get("nlp", 0.0) for r in results if r["reason"] in NLP_VERDICTS]
    to_verified = [r["timings"]["total"] for r in results if r["feasible"]]
    feasible_paths = [r["object_path"] for r in results if r["feasible"]]
    rng = random.Random(args.seed + 1)
    borrowed = rng.sample(feasible_paths, min(2, len(feasible_paths)))

    # audit of the prefilter's rejections (no_corridor; the start checks are definitions)
    proofs = [(r["i"], r["j"]) for r in infeasible if r["reason"] in ("no_corridor", "goal_yaw_outside_window")]
    if args.prefilter_audit and len(proofs) > args.prefilter_audit:
        proofs = rng.sample(proofs, args.prefilter_audit)
    audit_paths = rng.sample(feasible_paths, min(3, len(feasible_paths)))
    # false-negative audit of every other infeasible verdict the planner gives
    called = [(r["i"], r["j"]) for r in infeasible if r["reason"] not in START_CHECKS]
    fn_sample = rng.sample(called, min(args.audit, len(called)))
    with _pool(args.workers, tmp / f"cache-{Path(task).stem}-audit") as pool:
        pre_audit, _ = _run(pool, audit_chunk, task, proofs, args.workers, audit_paths) if proofs else ([], 0.0)
        fn_audit, fn_wall = _run(pool, audit_chunk, task, fn_sample, args.workers, borrowed) if fn_sample else \
            ([], 0.0)

    report = {
        "task": task, "m": m, "pairs_total": len(all_pairs), "pairs_sampled": len(pairs), "seed": args.seed,
        "verdicts": verdicts,
        "prefilter": {"grid_build_s": grid_build, "median_s_all": _median(pre_times),
                      "median_s_after_start_checks": _median(passed),
                      "share_of_infeasible_rejected_at_once": len(rejected_at_once) / max(1, len(infeasible)),
                      "audit_pairs": len(pre_audit), "audit_found_feasible": sum(a["found"] for a in pre_audit)},
        "nlp": {"median_s_to_verified": _median(nlp_feasible), "n_verified": len(nlp_feasible),
                "median_s_to_infeasible": _median(nlp_infeasible), "n_infeasible": len(nlp_infeasible)},
        "pair": {"median_s_to_verified_any_route": _median(to_verified),
                 "feasible_by_rigid_corridor": sum(1 for r in results if r["feasible"] and r["attempts"] == 0)},
        "labels_per_s": {"workers": args.workers, "shipped": len(pairs) / wall, "wall_s": wall,
                         "one_process_shipped": len(head) / wall_head, "one_process_baseline": len(head) / wall_base,
                         "baseline_pairs": len(head),
                         "ratio_shipped_over_baseline": wall_base / wall_head,
                         "baseline_feasible": sum(r["feasible"] for r in head_baseline),
                         "shipped_feasible_same_pairs": sum(r["feasible"] for r in head_shipped)},
        "false_negative_audit": {"pairs": len(fn_audit), "found_feasible": sum(a["found"] for a in fn_audit),
                                 "share": sum(a["found"] for a in fn_audit) / max(1, len(fn_audit)),
                                 "wall_s": fn_wall,
                                 "found": [(a["i"], a["j"], by_pair[(a["i"], a["j"])]["reason"], a["detail"])
                                           for a in fn_audit if a["found"]]},
    }
    _print(report)
    return report


def _print(r: dict) -> None:
    p, n, lps, fn = r["prefilter"], r["nlp"], r["labels_per_s"], r["false_negative_audit"]
    print("verdicts:", ", ".join(f"{k} {v}" for k, v in sorted(r["verdicts"].items(), key=lambda kv: -kv[1])))
    print(f"prefilter: median {1e3 * p['median_s_all']:.2f} ms per pair ({1e3 * p['median_s_after_start_checks']:.2f}"
          f" ms past the start checks; grid built once in {p['grid_build_s']:.2f} s); rejects at once"
          f" {100 * p['share_of_infeasible_rejected_at_once']:.0f} % of the infeasible pairs (goal >= 50 %)")
    print(f"prefilter audit: {p['audit_found_feasible']} of {p['audit_pairs']} rejected pairs found feasible"
          " (goal 0)")
    print(f"NLP: median {n['median_s_to_verified']:.3f} s to a verified trajectory ({n['n_verified']} pairs, goal <="
          f" 0.3 s), {n['median_s_to_infeasible']:.3f} s to an infeasible verdict ({n['n_infeasible']} pairs, goal <="
          " 0.7 s)")
    print(f"pair: median {r['pair']['median_s_to_verified_any_route']:.3f} s to a verified trajectory by any route;"
          f" {r['pair']['feasible_by_rigid_corridor']} feasible by the rigid corridor alone")
    print(f"labels/s: {lps['shipped']:.2f} with {lps['workers']} workers over {r['pairs_sampled']} pairs (goal >= 30);"
          f" one process on the first {lps['baseline_pairs']} pairs: shipped {lps['one_process_shipped']:.2f},"
          f" baseline (no rigid corridor) {lps['one_process_baseline']:.2f}, ratio"
          f" {lps['ratio_shipped_over_baseline']:.2f}x; feasible found {lps['shipped_feasible_same_pairs']} vs"
          f" {lps['baseline_feasible']}")
    print(f"false-negative audit: {fn['found_feasible']} of {fn['pairs']} infeasible verdicts found feasible"
          f" ({100 * fn['share']:.1f} %, goal <= 2 %) in {fn['wall_s']:.0f} s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS))
    parser.add_argument("--pairs", type=int, default=300,
                        help="seeded sample of unordered pairs per task (0: all of them, as the goal is stated)")
    parser.add_argument("--baseline-pairs", type=int, default=60)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--audit", type=int, default=200, help="infeasible verdicts re-searched per task")
    parser.add_argument("--prefilter-audit", type=int, default=200,
                        help="prefilter rejections re-planned per task (a seeded sample; 0: all of them)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "out/bench/planner.json")
    args = parser.parse_args()
    print(f"bench/planner.py on {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')}")
    with tempfile.TemporaryDirectory(prefix="cograsp-bench-") as tmp:
        reports = [bench_task(task, args, Path(tmp)) for task in args.tasks]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(reports, indent=1, default=float))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
