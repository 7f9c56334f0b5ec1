"""NLP stage benchmark: the first formulation against the vectorised one on the same NLP inputs.

The NLP inputs (formation, segment regions, warm start) of a fixed list of pairs are built once, the way
``CooperativePlanner.plan_pair`` builds them (prefilter, corridor, direct routes, regions: a fresh planner without
the region cache, pairs in the listed order; ``CooperativePlanner.nlp_problem``), and saved to ``--problems`` for
later runs (``bench/nlp_problems.py``). Then, in this one process and interleaved pair by pair, the planner's NLP
stage (``cograsp.runtime.planning.nlp_stage.solve_stage``: SNOPT, SNOPT from the straightened start, IPOPT; each
solution re-checked; the first verified one wins) runs for

* ``old``: the first formulation (``bench/nlp_per_segment.py``: one dense Python callback per segment, every chain
  equality a constraint) with its caps (SNOPT 300 major / 4000 minor iterations);
* ``new, same attempts``: the vectorised formulation with the shipped ``NlpOptions``, all three attempts (what
  ``plan_pair`` does today);
* ``new, stop when hopeless``: the same, but a failed attempt that ended with the solver's infeasibility exit or its
  iteration limit ends the stage (``NlpOptions.stop_when_hopeless``, the planner's default).

It prints, per variant, the median NLP seconds to a verified trajectory and to an infeasible verdict, the ratios
against ``old``, and whether the verdicts match ``old`` pair by pair: feasible pairs lost (exit status 1) or gained.

    .venv/bin/python bench/nlp.py [--task configs/tasks/bench_bar.yaml] [--pairs I,J ... | --sample N]
                                  [--problems FILE] [--rebuild] [--out out/bench/nlp.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the pairs of the training bar that reach the NLP (a profile of 150 seeded pairs, one process, no cache)
BAR_PAIRS = ((32, 39), (12, 66), (20, 78), (17, 61), (30, 52), (20, 69), (21, 70), (16, 67), (7, 47), (10, 78),
             (30, 78), (12, 60), (4, 31), (29, 39), (30, 42), (7, 63), (21, 45), (22, 47), (8, 39), (30, 71),
             (28, 71))
OLD_CAPS = {"major_iterations": 300, "minor_iterations": 4000}


def build_problems(task: str, pairs, path: Path) -> dict:

    from cograsp.runtime.drake_log import quiet_drake

    quiet_drake()
    from nlp_problems import save_problems

    from cograsp.runtime.planning.nlp_stage import NlpProblem
    from cograsp.runtime.planning.planner import CooperativePlanner, PlannerOptions
    from cograsp.runtime.scene.tasks import load_task

    with tempfile.TemporaryDirectory(prefix="cograsp-bench-nlp-") as tmp:
        os.environ["COGRASP_CACHE"] = tmp
        planner = CooperativePlanner(load_task(ROOT / task).situation, options=PlannerOptions(use_cache=False))
        problems = {}
        t = time.perf_counter()
        for i, j in pairs:
            p = planner.nlp_problem(i, j)
            p = p if isinstance(p, NlpProblem) else None
            print(f"  inputs ({i}, {j}): {'does not reach the NLP' if p is None else f'{len(p.segments)} segments'}"
                  f" ({p.seconds if p else 0.0:.2f} s)", flush=True)
            if p is not None:
                problems[(i, j)] = p
    print(f"built {len(problems)} NLP inputs of {len(pairs)} pairs in {time.perf_counter() - t:.1f} s")
    save_problems(path, problems)
    return problems


def _solve(solvers: dict, name: str) -> dict:
    """The ``solve`` argument of ``solve_stage`` for variant ``name`` (none: the runtime's formulation)."""
    return {"solve": solvers[name]} if name in solvers else {}


def _median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="configs/tasks/bench_bar.yaml")
    parser.add_argument("--pairs", nargs="+", help="I,J pairs (default: the training bar's list)")
    parser.add_argument("--sample", type=int, help="instead of --pairs: the first N of the seeded shuffle of all"
                        " unordered pairs (bench/planner.py's sample, seed 0); those that reach the NLP are kept")
    parser.add_argument("--problems", type=Path, help="NLP inputs file (default out/bench/nlp-TASK.npz)")
    parser.add_argument("--rebuild", action="store_true", help="build the NLP inputs even if the file exists")
    parser.add_argument("--out", type=Path, default=ROOT / "out/bench/nlp.json")
    args = parser.parse_args()
    pairs = [tuple(int(v) for v in p.split(",")) for p in args.pairs] if args.pairs else list(BAR_PAIRS)
    suffix = ""
    if args.sample:
        import random

        from cograsp.runtime.grasping.candidates import sample_grasp_candidates
        from cograsp.runtime.scene.tasks import load_task as _load

        m = sample_grasp_candidates(_load(ROOT / args.task).situation).m
        pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
        random.Random(0).shuffle(pairs)
        pairs = pairs[: args.sample]
        suffix = f"-sample{args.sample}"
    path = args.problems or ROOT / f"out/bench/nlp-{Path(args.task).stem}{suffix}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    print(f"bench/nlp.py on {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')}, task {args.task}")

    import nlp_per_segment
    from nlp_problems import load_problems

    from cograsp.runtime.planning.nlp import NlpOptions
    from cograsp.runtime.planning.nlp_stage import solve_stage
    from cograsp.runtime.scene.tasks import load_task

    if args.rebuild or not path.is_file():
        problems = build_problems(args.task, pairs, path)
    else:
        problems = load_problems(path)
        print(f"loaded {len(problems)} NLP inputs from {path}")
    problems = {k: problems[k] for k in pairs if k in problems}
    if not problems:
        print("none of these pairs reaches the NLP: nothing to time")
        return 0
    situation = load_task(ROOT / args.task).situation

    variants = {
        "old": NlpOptions(stop_when_hopeless=False)._replace(**OLD_CAPS),
        "new, same attempts": NlpOptions(stop_when_hopeless=False),
        "new, stop when hopeless": NlpOptions(),
    }
    solvers = {"old": nlp_per_segment.solve_chain}
    names = list(variants)
    # warm both code paths (imports, first solver start) before timing
    first = next(iter(problems.values()))
    for name, v in variants.items():
        solve_stage(situation, first, v, attempts=(("snopt", False),), **_solve(solvers, name))
    rows = []
    for n, (key, problem) in enumerate(problems.items()):
        order = names if n % 2 == 0 else names[::-1]   # interleaved: load drift hits every variant alike
        out = {}
        for name in order:
            r = solve_stage(situation, problem, variants[name], **_solve(solvers, name))
            out[name] = {"verdict": r.verdict, "nlp_s": r.nlp_seconds, "recheck_s": r.recheck_seconds,
                         "attempts": r.attempts, "statuses": r.statuses}
        rows.append({"pair": key, "segments": len(problem.segments), **out})
        print(f"({key[0]:2d}, {key[1]:2d}) M={len(problem.segments):2d}  " + "  ".join(
            f"{name}: {out[name]['verdict']} {out[name]['nlp_s']:.3f} s/{out[name]['attempts']}" for name in names),
            flush=True)

    summary = {}
    for name in names:
        feas = [r[name]["nlp_s"] for r in rows if r["old"]["verdict"] == "feasible"]
        infeas = [r[name]["nlp_s"] for r in rows if r["old"]["verdict"] != "feasible"]
        match = sum(r[name]["verdict"] == r["old"]["verdict"] for r in rows)
        lost = [r["pair"] for r in rows if r["old"]["verdict"] == "feasible" and r[name]["verdict"] != "feasible"]
        gained = [r["pair"] for r in rows if r["old"]["verdict"] != "feasible" and r[name]["verdict"] == "feasible"]
        summary[name] = {"median_s_feasible": _median(feas), "median_s_infeasible": _median(infeas),
                         "n_feasible": len(feas), "n_infeasible": len(infeas), "verdicts_match": match,
                         "feasible_lost": lost, "feasible_gained": gained,
                         "total_s": sum(r[name]["nlp_s"] for r in rows)}
    base = summary["old"]
    print(f"\nNLP stage on {len(rows)} pairs ({base['n_feasible']} verified feasible by old, {base['n_infeasible']}"
          " not): median seconds in the solver calls")
    for name in names:
        s = summary[name]
        s["ratio_feasible"] = base["median_s_feasible"] / s["median_s_feasible"]
        s["ratio_infeasible"] = base["median_s_infeasible"] / s["median_s_infeasible"]
        s["ratio_total"] = base["total_s"] / s["total_s"]
        print(f"  {name:24s} to verified {s['median_s_feasible']:.3f} s ({s['ratio_feasible']:.2f}x),"
              f" to infeasible {s['median_s_infeasible']:.3f} s ({s['ratio_infeasible']:.2f}x), total"
              f" {s['total_s']:.1f} s ({s['ratio_total']:.2f}x); verdicts as old: {s['verdicts_match']}/{len(rows)},"
              f" feasible lost {len(s['feasible_lost'])}, gained {len(s['feasible_gained'])}")
    mismatches = [(r["pair"], {n: r[n]["verdict"] for n in names}) for r in rows
                  if any(r[n]["verdict"] != r["old"]["verdict"] for n in names)]
    for pair, verdicts in mismatches:
        print(f"  verdicts differ for {pair}: {verdicts}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"task": args.task, "rows": rows, "summary": summary}, indent=1, default=float))
    print(f"wrote {args.out}")
    # a pair that only the new formulation verifies is a gain; one it loses fails the benchmark
    return 1 if any(summary[name]["feasible_lost"] for name in names) else 0


if __name__ == "__main__":
    sys.exit(main())
