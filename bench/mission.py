"""Mission benchmark: decision latency, ranked against random order, and transport success in the twin.

For a seeded sample of situations (default: the 180 novel-object situations of the generalisation dataset, paper
Sec. IV-C, plus the default lab task) it measures, per situation:

* the decision as the executive makes it (``runtime.mission.decide``): candidates, ONNX ranking of every pair,
  the planner in rank order until one is feasible or k pairs were searched past its start checks and prefilters
  (those they prove infeasible, in ms, do not count; at most the mission's ``max_screened`` looked at), each
  feasible one's transport timed with Ruckig and re-checked (``time_verified``; a pair no timing keeps inside its
  corridor is passed over, as the executive does); the latency from the situation to the timed transport
  setpoints, with ranking, planning and timing apart;
* the same planner and rule on the pairs in uniformly random order (the baseline): planner calls and time to the
  first feasible pair; the ratios random / ranked are printed;
* the chosen pair's timed transport replayed in the twin (``sim_twin.replay``: both robots, hinge grasps, every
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
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _timed_replay(situation, timed, grasp_indices):
    from sim_twin.replay import replay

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
    import math

    from runtime.planning.formation import grasp_bearings

    bearings = grasp_bearings(situation, formation.q0, formation.p_object_grasp)[0]
    out = []
    for (lo, hi), b in zip(formation.bearing_range, bearings):
        if lo <= -math.pi and hi >= math.pi:
            out.append("free")
            continue
        q1 = -(lo + hi) / 2.0
        out.append("facing" if abs(math.remainder(q1 - b, math.tau)) < 1.0 else "away")
    return out


def one_situation(situation, ranker, k: int, seed: int, ranked_first: bool, mission_cfg,
                  orders: tuple[str, ...] = ("ranked", "random")) -> dict:
    from runtime.errors import TimingError
    from runtime.grasping.candidates import sample_grasp_candidates
    from runtime.mission.decide import UNTIMED, decide
    from runtime.mission.motions import transport_limits
    from runtime.planning.planner import CooperativePlanner, prepare_scene
    from runtime.timing.verified import time_verified
    from sim_twin.replay import as_carried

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
                   accept=accept)
        total = time.perf_counter() - t
        untimed = [t for t in d.tried if t["verdict"] == UNTIMED]
        entry = {"feasible": d.result is not None, "rank": d.rank, "planner_calls": d.planner_calls,
                 "planned": d.planned, "untimed": [{"pair": t["pair"], "rank": t["rank"], "why": t["why"]}
                                                   for t in untimed],
                 "ranking_s": d.ranking_s, "planning_s": d.planning_s, "timing_s": d.accept_s,
                 "to_decision_s": total,
                 # every pair looked at, so that other search orders can be replayed from these verdicts
                 "tried": [{"rank": t["rank"], "pair": t["pair"], "verdict": t["verdict"], "s": t["s"]}
                           for t in d.tried]}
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
        rows, args.k, args.model = _load_rows(args.report_from)
        if args.k_curve:
            try:
                k_curve_report(rows, sorted(set(args.k_curve)), args.plot)
            except ValueError as exc:
                ap.error(str(exc))
            return 0
        report(rows, args)
        if args.versus:
            rows_b, k_b, model_b = _load_rows(args.versus)
            if k_b != args.k:
                ap.error(f"--versus: run B used k = {k_b}, run A k = {args.k}: compare runs with the same k")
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

    from runtime.drake_log import quiet_drake

    quiet_drake()
    from runtime.config.reader import atomic_write_bytes
    from runtime.mission.config import load_mission
    from runtime.progress import Progress
    from runtime.ranking.onnx_ranker import OnnxGraspRanker
    from runtime.scene.datasets import load_dataset
    from runtime.scene.tasks import load_task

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


def _load_rows(paths: list[str]) -> tuple[list[dict], int, str]:
    """(rows, k, model) of the JSON files of one run's parts; each row also gets its run's ``k`` and
    ``max_screened``."""
    rows, k, model = [], None, None
    for path in paths:
        doc = json.loads(Path(path).read_text())
        k, model = doc["args"]["k"], doc["args"]["model"]
        # runs before --max-screened, or without it, screened what the mission config said (0: unknown)
        rows += [dict(r, k=k, max_screened=doc["args"].get("max_screened") or 0) for r in doc["rows"]]
    return rows, k, model


def mixed_search(row: dict, pattern: str, k: int) -> tuple[bool, int, float]:
    """Replay a mixed search order from the verdicts a row's two orders recorded (``tried``): ``pattern`` cycles
    through the next untried pair of the ranked (``R``) or random (``Q``) order, e.g. ``RQ`` alternates; the search
    ends at the first feasible pair, after ``k`` pairs searched past the start checks and prefilters (as
    ``runtime.mission.decide``), or when the pattern's orders run out. Exact while no pair was feasible before,
    since the planner's verdicts do not depend on the order until a verified path can be borrowed.
    Returns (found, pairs searched before it, planner seconds)."""
    from runtime.mission.decide import is_search

    if not pattern or set(pattern) - {"R", "Q"}:
        raise ValueError(f"mix pattern {pattern!r}: use the letters R (ranked) and Q (random), e.g. RQ")
    names = {c: name for c, name in (("R", "ranked"), ("Q", "random")) if c in pattern}
    if any("tried" not in row.get(name, {}) for name in names.values()):
        raise ValueError(f"{row['situation']}: no verdicts recorded (a bench run from before they were kept, or"
                         " one that ran the other order alone)")
    streams = {c: [t for t in row[name]["tried"] if t["verdict"] != "start"] for c, name in names.items()}
    at = {"R": 0, "Q": 0}
    seen: set[tuple[int, int]] = set()
    searched, seconds, step = 0, 0.0, 0
    while searched < k:
        if all(at[c] >= len(streams[c]) for c in set(pattern)):
            return False, searched, seconds
        c = pattern[step % len(pattern)]
        step += 1
        s = streams[c]
        while at[c] < len(s) and tuple(sorted(s[at[c]]["pair"])) in seen:
            at[c] += 1
        if at[c] >= len(s):
            continue
        t = s[at[c]]
        at[c] += 1
        seen.add(tuple(sorted(t["pair"])))
        seconds += float(t["s"] or 0.0)
        if t["verdict"] == "feasible":
            return True, searched, seconds
        searched += is_search(t["verdict"])
    return False, searched, seconds


def mix_report(rows: list[dict], patterns: list[str], k: int) -> None:
    rows = [r for r in rows if "skipped" not in r]
    print(f"mixed search orders replayed from the recorded verdicts (k = {k}; R ranked, Q random):")
    for pattern in patterns:
        runs = [mixed_search(r, pattern, k) for r in rows]
        found = [n for ok, n, _ in runs if ok]
        print(f"  {pattern:<6} found {len(found)}/{len(rows)}, pairs searched before it: median "
              f"{_med(found) if found else float('nan'):.0f}; planner time {sum(s for _, _, s in runs):.0f} s")


class KCurvePoint(NamedTuple):
    """What one order found within ``k`` searched pairs: situations ``found``, ``clean`` (ranked order: the pair it
    found replayed with no contact), ``short`` (not found, and the longest recorded search was cut by its run's
    smaller k: unknown), and the decision latencies [s] of the situations found (ranked order)."""

    k: int
    found: int
    clean: int
    short: int
    latencies: list[float]


def _longest_searches(rows: list[dict], order: str) -> dict[str, dict]:
    """Per situation, the row whose ``order`` searched furthest: the largest k, then the largest ``--max-screened``
    (the first such row where runs tie)."""
    best: dict[str, dict] = {}

    def reach(r):
        return r["k"], r.get("max_screened", 0)

    for r in rows:
        if "skipped" not in r and order in r and (r["situation"] not in best or reach(r) > reach(best[r["situation"]])):
            best[r["situation"]] = r
    return best


def k_curve(rows: list[dict], ks: list[int], order: str = "ranked") -> list[KCurvePoint]:
    """``order``'s search cut at each of ``ks`` searched pairs, replayed from the recorded verdicts (exact: a
    search cut at k is the first k searched pairs of a longer one, up to the first feasible). ``rows`` may come
    from runs with different ``k`` (each row carries its run's): per situation the row whose ``order`` searched
    furthest is used, so a ranked-only run at a large k extends an earlier run of both orders."""
    pattern = {"ranked": "R", "random": "Q"}[order]
    best = _longest_searches(rows, order)
    points = []
    for k in ks:
        found = clean = short = 0
        latencies = []
        for r in best.values():
            ok, searched, _ = mixed_search(r, pattern, k)
            if ok:
                found += 1
                clean += bool(r[order].get("replay_clean", False))
                if "latency_s" in r[order]:
                    latencies.append(r[order]["latency_s"])
            elif r["k"] < k and searched == r["k"]:
                short += 1   # cut by its run's k (a search that ran out of pairs stays a miss at any k)
        points.append(KCurvePoint(k, found, clean, short, latencies))
    return points


def k_curve_report(rows: list[dict], ks: list[int], plot: str | None = None) -> None:
    """Both orders' k curves, against the situations solvable by any recorded search (of either order, at any
    recorded k): how far a larger k closes the gap to the goal, and what it costs in latency. ``plot``: a PNG of
    the curves at every k up to the largest of ``ks``."""
    from runtime.mission.decide import is_search

    solvable = {r["situation"] for r in rows if "skipped" not in r and r.get("solvable")}
    k_max = {o: max((r["k"] for r in rows if o in r), default=0) for o in ("ranked", "random")}
    n = len({r["situation"] for r in rows if "skipped" not in r})
    print(f"{n} situations, {len(solvable)} solvable by some recorded search (ranked up to k = {k_max['ranked']},"
          f" random up to k = {k_max['random']})")
    print("   k | ranked found  clean (of solvable)  latency median  p90 | random found | not run that far: ranked,"
          " random")
    curves = {o: k_curve(rows, ks, o) for o in ("ranked", "random")}
    for rk, rq in zip(curves["ranked"], curves["random"]):
        lat = rk.latencies
        p90 = float(np.percentile(lat, 90)) if lat else float("nan")
        print(f"  {rk.k:>3} | {rk.found:>12}  {rk.clean:>5} ({100 * rk.clean / max(len(solvable), 1):3.0f} %)"
              f"        {_med(lat):7.2f} s {p90:6.1f} s | {rq.found:>12} | {rk.short}, {rq.short}")
    for order in ("ranked", "random"):
        misses = [r for r in _longest_searches(rows, order).values() if not r[order]["feasible"]]
        ran_out = [r for r in misses if sum(is_search(t["verdict"]) for t in r[order]["tried"]) < r["k"]]
        if misses:
            print(f"  {order} order: {len(misses)} searches found nothing; {len(ran_out)} of them ran out of pairs"
                  f" (or of the mission's max_screened) before their k")
    if plot:
        _plot_k_curves(rows, max(ks), len(solvable), n, plot)


def _plot_k_curves(rows: list[dict], k_max: int, solvable: int, n: int, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from runtime.viz.scene_plot import save_figure

    ks = list(range(1, k_max + 1))
    ranked, rand = k_curve(rows, ks, "ranked"), k_curve(rows, ks, "random")
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(ks, [p.found for p in ranked], lw=1.8, label="ranked order: found a feasible, timed pair")
    ax.plot(ks, [p.clean for p in ranked], lw=1.0, ls="--", label="ranked order: transported with no contact")
    known = [p.k for p in rand if p.short == 0]
    ax.plot(known, [p.found for p in rand][:len(known)], lw=1.8, label="random order: found")
    ax.axhline(solvable, color="0.3", lw=0.8, label=f"solvable by some recorded search ({solvable})")
    ax.axhline(0.95 * solvable, color="0.3", lw=0.8, ls=":", label="goal: 95 % of those transported clean")
    ax.set_xlabel("k: pairs searched past the start checks and prefilters")
    ax.set_ylabel(f"situations (of {n})")
    ax.set_xlim(0, k_max)
    ax.set_ylim(0, None)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    print(f"wrote {path}")


class PairedOutcome(NamedTuple):
    """One outcome of two runs on the situations both ran: names where only A (only B) had it, how many had it in
    both and in neither, and the exact two-sided sign-test p-value over the discordant situations (1.0 when
    there are none)."""

    only_a: list[str]
    only_b: list[str]
    both: int
    neither: int
    p_value: float


def sign_test(a: int, b: int) -> float:
    """Exact two-sided sign test: the chance of a split at least as uneven as ``a`` : ``b`` among ``a + b``
    discordant situations when either run is as likely to win each."""
    n, low = a + b, min(a, b)
    if n == 0:
        return 1.0
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(low + 1)) / 2.0 ** n)


def paired_outcome(rows_a: list[dict], rows_b: list[dict], outcome) -> PairedOutcome:
    """``outcome(row) -> bool`` compared situation by situation on the situations both runs hold."""
    a = {r["situation"]: bool(outcome(r)) for r in rows_a if "skipped" not in r}
    b = {r["situation"]: bool(outcome(r)) for r in rows_b if "skipped" not in r}
    shared = sorted(a.keys() & b.keys())
    if not shared:
        raise ValueError("--versus: the two runs share no situation (run both on the same sample)")
    only_a = [n for n in shared if a[n] and not b[n]]
    only_b = [n for n in shared if b[n] and not a[n]]
    both = sum(a[n] and b[n] for n in shared)
    return PairedOutcome(only_a, only_b, both, len(shared) - both - len(only_a) - len(only_b),
                         sign_test(len(only_a), len(only_b)))


def versus_report(rows_a: list[dict], rows_b: list[dict], model_a: str, model_b: str) -> None:
    """Two runs (e.g. two models) on the same situations, situation by situation: what a difference in the counts
    is worth (with 61 situations, 2 : 0 discordant situations is p = 0.5)."""
    found = paired_outcome(rows_a, rows_b, lambda r: r["ranked"]["feasible"])
    clean = paired_outcome(rows_a, rows_b, lambda r: r["ranked"].get("replay_clean", False))
    n = found.both + found.neither + len(found.only_a) + len(found.only_b)
    print(f"\nA = {Path(model_a).name} against B = {Path(model_b).name}, on the {n} situations both ran (ranked order,"
          " k as run):")
    for what, o in (("found a feasible pair", found), ("transported clean", clean)):
        print(f"  {what}: A {o.both + len(o.only_a)}, B {o.both + len(o.only_b)}; only A {len(o.only_a)}, only B"
              f" {len(o.only_b)} (sign test p = {o.p_value:.2f})")
        for tag, names in (("only A", o.only_a), ("only B", o.only_b)):
            if names:
                print(f"    {tag}: {', '.join(names)}")
    by_b = {r["situation"]: r for r in rows_b if "skipped" not in r}
    ranks = [(r["ranked"]["planner_calls"], by_b[r["situation"]]["ranked"]["planner_calls"]) for r in rows_a
             if "skipped" not in r and r["situation"] in by_b and r["ranked"]["feasible"]
             and by_b[r["situation"]]["ranked"]["feasible"]]
    if ranks:
        wins_a, wins_b = sum(x < y for x, y in ranks), sum(y < x for x, y in ranks)
        print(f"  where both found one ({len(ranks)}): planner calls to the first feasible, median A "
              f"{_med([x for x, _ in ranks]):.0f} vs B {_med([y for _, y in ranks]):.0f}; fewer calls: A {wins_a},"
              f" B {wins_b}, tied {len(ranks) - wins_a - wins_b} (sign test p = {sign_test(wins_a, wins_b):.2f})")


def _med(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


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
        print(f"  {key:<12} median {_med(vals):7.3f} s   p90 {p90:7.3f} s")
    both = [(a, b) for a, b in zip(ranked, rand) if a["feasible"] and b["feasible"]]
    print(f"ranked vs random order (same planner, k = {args.k}):")
    print(f"  found a feasible pair: ranked {sum(r['feasible'] for r in ranked)}/{len(rows)}, random "
          f"{sum(r['feasible'] for r in rand)}/{len(rows)}")
    if both:
        calls = _med([b["planner_calls"] for _, b in both]) / max(_med([a["planner_calls"] for a, _ in both]), 1e-9)
        time_ratio = _med([b["to_decision_s"] for _, b in both]) / max(_med([a["to_decision_s"] for a, _ in both]),
                                                                        1e-9)
        ranked_calls = _med([a["planner_calls"] for a, _ in both])
        random_calls = _med([b["planner_calls"] for _, b in both])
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
