"""Mission benchmark: decision latency, ranked against random order, and transport success in the twin.

For a seeded sample of situations (default: the 180 novel-object situations of the generalisation dataset, paper
Sec. IV-C, plus the default lab task) it measures, per situation:

* the decision as the executive makes it (``cograsp.runtime.mission.decide``): candidates, ONNX ranking of every pair,
  the planner in rank order until one is feasible or k pairs were searched past its start checks and prefilters
  (those they prove infeasible, in ms, do not count; at most the mission's ``max_screened`` looked at), each
  feasible one's transport timed with Ruckig and re-checked (``time_verified``; a pair no timing keeps inside its
  corridor is passed over, as the executive does); the latency from the situation to the timed transport
  setpoints, with ranking, planning and timing apart. As the mission config's ``fast_first`` (or ``--judges``):
  the k pairs first by the fast judge, the full planner only on those it leaves unproved (``--judges full``: the
  full planner on each, for a comparison by ``--versus``);
* the same planner and rule on the pairs in uniformly random order (the baseline): planner calls and time to the
  first feasible pair; the ratios random / ranked are printed;
* the chosen pair's timed transport replayed in the twin (``cograsp.sim_twin.replay``: both robots, hinge grasps, every
  contact reported) with the object carried where the mission carries it (``arm.lift`` above its rest height):
  success = transported with no contact reported.

A situation counts as solvable when either order found a feasible pair (there are no exhaustive labels to say so).
Both orders share one region cache per run (a temporary folder); the order that runs first alternates between
situations so that neither profits from the other's regions more often.

    .venv/bin/python bench/mission.py [--situations 60] [--k K] [--seed 0] [--no-default] [--orders ranked random]
                                      [--max-screened N] [--part K/N] [--out out/bench/mission.json]
    .venv/bin/python bench/mission.py --report-from out/bench/mission_1.json out/bench/mission_2.json

``--part K/N`` runs every N-th situation of the sample from the K-th (1-based), so that N processes share a
sample; ``--report-from`` prints the report of the rows of several such runs together, and with ``--mix RQ ...``
what mixed search orders would have found (``mixed_search``) from the verdicts both orders recorded. With
``--versus B.json ...`` it compares those rows (run A, e.g. one model) with run B's situation by situation: the
situations only one of them decided or transported clean, and exact sign tests over them (``paired_outcome``),
so that a difference of a few situations is not taken for a better model.

    .venv/bin/python bench/mission.py --report-from A_1.json A_2.json --versus B_1.json B_2.json

``--k`` and ``--max-screened`` default to the mission config's ``top_k`` and ``max_screened``. ``--k-curve 1 5 20
60`` reports what each order would have found with a smaller k, from the recorded verdicts (a search cut at k is
the first k searched pairs of a longer one), and takes runs with different k together: a run of one order alone
(``--orders ranked``) on the situations an earlier run left undecided extends it to a larger k. ``--plot PNG``
draws the curves.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _timed_replay(situation, timed, grasp_indices):
    from cograsp.sim_twin.replay import replay

    class Sampled:
        """The 50 Hz timed path as a trajectory (linear between setpoints)."""

        duration = float(timed.times[-1])

        def at(self, t):
            t = np.atleast_1d(np.asarray(t, dtype=float))
            return np.stack([np.interp(t, timed.times, timed.q[:, d]) for d in range(timed.q.shape[1])], axis=1)

    return replay(situation, Sampled(), grasp_indices, stop_at_first=True)


def arm_postures(situation, formation) -> list[str]:
    """Per robot, the arm posture the planner's yaw range counts on: joint 1 facing the grasp, or turned away
    (reaching back over the shoulder); the live arm takes the posture its IK reaches from its current joints."""

    from cograsp.runtime.planning.formation import grasp_bearings

    bearings = grasp_bearings(situation, formation.q0, formation.p_object_grasp)[0]
    out = []
    for (lo, hi), b in zip(formation.bearing_range, bearings):
        if lo <= -math.pi and hi >= math.pi:
            out.append("free")
            continue
        q1 = -(lo + hi) / 2.0
        out.append("facing" if abs(math.remainder(q1 - b, math.tau)) < 1.0 else "away")
    return out


def last_verdicts(tried: list[dict]) -> list[dict]:
    """One entry per pair looked at, in rank order: its last verdict, the seconds of all its calls."""
    out: dict[int, dict] = {}
    for t in tried:
        prev = out.get(t["rank"])
        s = t["s"] + (prev["s"] if prev else 0.0)
        out[t["rank"]] = {"rank": t["rank"], "pair": t["pair"], "verdict": t["verdict"], "s": s}
    return [out[r] for r in sorted(out)]


def one_situation(situation, ranker, k: int, seed: int, ranked_first: bool, mission_cfg,
                  orders: tuple[str, ...] = ("ranked", "random")) -> dict:
    from cograsp.runtime.errors import TimingError
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import UNTIMED, decide
    from cograsp.runtime.mission.motions import transport_limits
    from cograsp.runtime.planning.planner import CooperativePlanner, prepare_scene
    from cograsp.runtime.timing.verified import time_verified
    from cograsp.sim_twin.replay import as_carried

    row: dict = {"situation": situation.name}
    # as the mission does while it waits for the system: scene-only fields before the poses are known
    row["prepare_s"] = prepare_scene(situation)
    t0 = time.perf_counter()
    cands = sample_grasp_candidates(situation)
    row["candidates_s"] = time.perf_counter() - t0
    row["m"] = int(cands.m)
    if cands.m < 2:
        row["skipped"] = "fewer than 2 candidates"
        return row
    runs = {}
    limits = transport_limits(situation, mission_cfg)
    for order in (orders if ranked_first else orders[::-1]):
        planner = CooperativePlanner(situation, cands)
        timings = {}

        def accept(res, timings=timings):
            """As the executive: a feasible pair is the decision only if its transport can be timed inside its
            corridor (``time_verified``); otherwise the next pair is planned."""
            try:
                timings[(res.i, res.j)] = time_verified(situation, res.formation, res.chain, limits,
                                                        rate=mission_cfg.rate, usage=mission_cfg.usage).timed
            except TimingError as exc:
                return str(exc)
            return None

        t = time.perf_counter()
        d = decide(situation, cands, k, order, ranker=ranker, planner=planner, seed=seed,
                   max_screened=mission_cfg.max_screened, per_grasp_pair=mission_cfg.per_grasp_pair,
                   accept=accept, fast_first=mission_cfg.fast_first)
        total = time.perf_counter() - t
        untimed = [t for t in d.tried if t["verdict"] == UNTIMED]
        entry = {"feasible": d.result is not None, "rank": d.rank, "planner_calls": d.planner_calls,
                 "planned": d.planned, "untimed": [{"pair": t["pair"], "rank": t["rank"], "why": t["why"]}
                                                   for t in untimed],
                 "ranking_s": d.ranking_s, "planning_s": d.planning_s, "timing_s": d.accept_s,
                 "to_decision_s": total,
                 "fast_first": mission_cfg.fast_first,
                 "full_planner_calls": sum(1 for t in d.tried if t.get("judge") == "full"),
                 # every pair looked at, so that other search orders can be replayed from these verdicts (a pair
                 # the fast judge left to the full planner: its last verdict, its seconds summed)
                 "tried": last_verdicts(d.tried)}
        if d.result is not None and order == "ranked":
            entry["pair"] = [int(d.result.i), int(d.result.j)]
            entry["postures"] = arm_postures(situation, d.result.formation)
            entry["latency_s"] = row["candidates_s"] + total
            g = (int(cands.grasp_index[d.result.i]), int(cands.grasp_index[d.result.j]))
            rep = _timed_replay(as_carried(situation, mission_cfg.arm.lift), timings[(d.result.i, d.result.j)], g)
            entry["replay_clean"] = rep.clean
            entry["replay_first"] = rep.first.describe() if rep.first is not None else ""
        runs[order] = entry
    row.update(runs)
    row["solvable"] = any(run["feasible"] for run in runs.values())
    return row


from cograsp.learning.evaluate.searches import (  # noqa: E402  (after the path set-up)
    k_curve_report,
    load_runs,
    median_of,
    mix_report,
    versus_report,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=str(ROOT / "configs/datasets/generalisation.yaml"))
    ap.add_argument("--situations", type=int, default=60, help="seeded sample of the dataset (default 60)")
    ap.add_argument("--k", type=int, default=None, help="pairs searched per order (default: the mission config's"
                    " top_k)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default=str(ROOT / "models/ce_planner.onnx"))
    ap.add_argument("--no-default", action="store_true", help="leave out the default lab task")
    ap.add_argument("--out", default=str(ROOT / "out/bench/mission.json"))
    ap.add_argument("--part", default="1/1", help="K/N: every N-th situation of the sample from the K-th")
    ap.add_argument("--report-from", nargs="+", metavar="JSON", help="report the rows of earlier runs together")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these situations of the dataset (by name) instead")
    ap.add_argument("--versus", nargs="+", metavar="JSON", help="with --report-from: compare those rows (A) with"
                    " these runs' (B) situation by situation, with sign tests")
    ap.add_argument("--mix", nargs="+", metavar="PATTERN", help="with --report-from: mixed search orders replayed"
                    " from the recorded verdicts, e.g. R Q RQ RRQ (R ranked, Q random)")
    ap.add_argument("--k-curve", nargs="+", type=int, metavar="K", help="with --report-from: what each order found"
                    " within K searched pairs, from the verdicts of runs with k >= K (runs with different k may be"
                    " given together: per situation and order the longest search is used)")
    ap.add_argument("--plot", metavar="PNG", help="with --k-curve: draw both orders' curves (every k up to the"
                    " largest K) into this picture")
    ap.add_argument("--max-screened", type=int, default=None, metavar="N", help="ranked (or random) pairs looked"
                    " at, at most (default: the mission config's max_screened)")
    ap.add_argument("--judges", choices=("fast-first", "full"), default=None, help="fast-first: each searched"
                    " pair first by the fast judge, the full planner only on those it leaves unproved; full: the full"
                    " planner on each (default: the mission config's fast_first)")
    ap.add_argument("--orders", nargs="+", choices=("ranked", "random"), default=["ranked", "random"],
                    help="the search orders to run (default both); one alone extends an earlier run of both to a"
                    " larger k, read together through --k-curve")
    args = ap.parse_args(argv)
    if args.max_screened is not None and args.max_screened < 1:
        ap.error(f"--max-screened: must be >= 1, got {args.max_screened}")
    if args.k_curve and not args.report_from:
        ap.error("--k-curve replays the verdicts of earlier runs: give them with --report-from")
    if args.k_curve and min(args.k_curve) < 1:
        ap.error(f"--k-curve: every K must be >= 1, got {min(args.k_curve)}")
    if args.mix and not args.report_from:
        ap.error("--mix replays the verdicts of earlier runs: give them with --report-from")
    if args.versus and not args.report_from:
        ap.error("--versus compares earlier runs: give run A with --report-from and run B with --versus")
    if args.report_from:
        rows, args.k, args.model = load_runs(args.report_from)
        if args.k_curve:
            try:
                k_curve_report(rows, sorted(set(args.k_curve)), args.plot)
            except ValueError as exc:
                ap.error(str(exc))
            return 0
        report(rows, args)
        if args.versus:
            rows_b, _, model_b = load_runs(args.versus)
            try:
                versus_report(rows, rows_b, args.model, model_b)
            except ValueError as exc:
                ap.error(str(exc))
        if args.mix:
            try:
                mix_report(rows, args.mix, args.k)
            except ValueError as exc:
                ap.error(str(exc))
        return 0
    try:
        part, parts = (int(v) for v in args.part.split("/"))
        if not 1 <= part <= parts:
            raise ValueError
    except ValueError:
        ap.error(f"--part: expected K/N with 1 <= K <= N, got {args.part!r}")

    from cograsp.runtime.drake_log import quiet_drake

    quiet_drake()
    from cograsp.runtime.config.reader import atomic_write_bytes
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.progress import Progress
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.scene.tasks import load_task

    ds = list(load_dataset(args.dataset).situations())
    rng = np.random.default_rng(args.seed)
    pick = sorted(rng.choice(len(ds), size=min(args.situations, len(ds)), replace=False).tolist())
    situations = [ds[i] for i in pick]
    if args.only:
        by_name = {s.name: s for s in ds}
        unknown = [n for n in args.only if n not in by_name]
        if unknown:
            ap.error(f"--only: not in {args.dataset}: {', '.join(unknown)}")
        situations = [by_name[n] for n in args.only]
    if not args.no_default:
        situations.insert(0, load_task(ROOT / "configs/tasks/default.yaml").situation)
    situations = situations[part - 1::parts]
    ranker = OnnxGraspRanker(args.model)
    cfg = load_mission("default")
    if args.k is None:
        args.k = cfg.top_k
    if args.max_screened is not None:
        cfg = dataclasses.replace(cfg, max_screened=args.max_screened)
    if args.judges is not None:
        cfg = dataclasses.replace(cfg, fast_first=args.judges == "fast-first")
    rows = []
    with tempfile.TemporaryDirectory(prefix="cograsp-bench-mission-") as tmp:
        os.environ["COGRASP_CACHE"] = tmp
        with Progress(len(situations), "situations") as bar:
            for n, s in enumerate(situations):
                rows.append(one_situation(s, ranker, args.k, args.seed + n, n % 2 == 0, cfg,
                                          tuple(dict.fromkeys(args.orders))))
                atomic_write_bytes(args.out, json.dumps({"args": vars(args), "rows": rows}, indent=1,
                                                        default=float).encode())
                bar.update(1, note=f"{sum(r.get('solvable', False) for r in rows)} solvable")
    report(rows, args)
    return 0


def report(rows: list[dict], args) -> None:
    rows = [r for r in rows if "skipped" not in r]
    ranked = [r.get("ranked", {"feasible": False}) for r in rows]   # a run may hold one order only (--orders)
    rand = [r.get("random", {"feasible": False}) for r in rows]
    dec = [r for r in ranked if r["feasible"]]
    print(f"\n{len(rows)} situations, k = {args.k}, model {Path(args.model).name}; this machine, load "
          f"{os.getloadavg()[0]:.1f}")
    print("decision latency (situation -> timed transport), ranked order, over situations decided:")
    for key in ("latency_s", "ranking_s", "planning_s", "timing_s"):
        vals = [r[key] for r in dec if key in r]
        p90 = np.percentile(vals, 90) if vals else float("nan")
        print(f"  {key:<12} median {median_of(vals):7.3f} s   p90 {p90:7.3f} s")
    both = [(a, b) for a, b in zip(ranked, rand) if a["feasible"] and b["feasible"]]
    print(f"ranked vs random order (same planner, k = {args.k}):")
    print(f"  found a feasible pair: ranked {sum(r['feasible'] for r in ranked)}/{len(rows)}, random "
          f"{sum(r['feasible'] for r in rand)}/{len(rows)}")
    if both:
        calls = (median_of([b["planner_calls"] for _, b in both])
                 / max(median_of([a["planner_calls"] for a, _ in both]), 1e-9))
        time_ratio = (median_of([b["to_decision_s"] for _, b in both])
                      / max(median_of([a["to_decision_s"] for a, _ in both]), 1e-9))
        ranked_calls = median_of([a["planner_calls"] for a, _ in both])
        random_calls = median_of([b["planner_calls"] for _, b in both])
        print(f"  where both found one ({len(both)}): planner calls to the first feasible, median ranked "
              f"{ranked_calls:.0f} vs random {random_calls:.0f} (ratio {calls:.2f}); time to decision ratio "
              f"random/ranked {time_ratio:.2f}")
    solvable = [r for r in rows if r["solvable"]]
    clean = [r for r in solvable if r.get("ranked", {}).get("replay_clean")]
    print(f"transport in the twin (replay of the timed path): {len(clean)}/{len(solvable)} solvable situations "
          f"transported with no contact ({100 * len(clean) / max(len(solvable), 1):.0f} %; goal >= 95 %)")
    untimed = [(r["situation"], u) for r, rk in zip(rows, ranked) for u in rk.get("untimed", [])]
    if untimed:
        print(f"  feasible pairs passed over, ranked order: no timing inside the planner's corridor ({len(untimed)};"
              f" the next ranked pair was planned):")
        for name, u in untimed[:8]:
            print(f"    {name} rank {u['rank']} pair {tuple(u['pair'])}: {u['why'][:120]}")
    # rows of runs made before untimed pairs were passed over: the decided pair itself was not timed
    stopped = [r["situation"] for r in solvable if "timing_error" in r.get("ranked", {})]
    if stopped:
        print(f"  decided but not timed within the planner's corridor ({len(stopped)}; the mission stops safely):"
              f" {', '.join(stopped)}")
    firsts = [r["ranked"]["replay_first"] for r in solvable if r.get("ranked", {}).get("replay_first")]
    for f in firsts[:8]:
        print(f"  first contact: {f}")


if __name__ == "__main__":
    sys.exit(main())
