"""Mission benchmark (issue H): decision latency, ranked against random order, and transport success in the twin.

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

A situation counts as solvable when either order found a feasible pair (no exhaustive labels exist yet: issue D).
Both orders share one region cache per run (a temporary folder); the order that runs first alternates between
situations so that neither profits from the other's regions more often.

    .venv/bin/python bench/mission.py [--situations 60] [--k 20] [--seed 0] [--no-default]
                                      [--part K/N] [--out out/bench/mission.json]
    .venv/bin/python bench/mission.py --report-from out/bench/mission_1.json out/bench/mission_2.json

``--part K/N`` runs every N-th situation of the sample from the K-th (1-based), so that N processes share a
sample; ``--report-from`` prints the report of the rows of several such runs together, and with ``--mix RQ ...``
what mixed search orders would have found (``mixed_search``) from the verdicts both orders recorded.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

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


def one_situation(situation, ranker, k: int, seed: int, ranked_first: bool, mission_cfg) -> dict:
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
    for order in (("ranked", "random") if ranked_first else ("random", "ranked")):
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
    row["solvable"] = runs["ranked"]["feasible"] or runs["random"]["feasible"]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=str(ROOT / "configs/datasets/generalisation.yaml"))
    ap.add_argument("--situations", type=int, default=60, help="seeded sample of the dataset (default 60)")
    ap.add_argument("--k", type=int, default=20, help="pairs verified per order (default 20, as the mission)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default=str(ROOT / "models/ce_planner.onnx"))
    ap.add_argument("--no-default", action="store_true", help="leave out the default lab task")
    ap.add_argument("--out", default=str(ROOT / "out/bench/mission.json"))
    ap.add_argument("--part", default="1/1", help="K/N: every N-th situation of the sample from the K-th")
    ap.add_argument("--report-from", nargs="+", metavar="JSON", help="report the rows of earlier runs together")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these situations of the dataset (by name) instead")
    ap.add_argument("--mix", nargs="+", metavar="PATTERN", help="with --report-from: mixed search orders replayed"
                    " from the recorded verdicts, e.g. R Q RQ RRQ (R ranked, Q random)")
    args = ap.parse_args(argv)
    if args.mix and not args.report_from:
        ap.error("--mix replays the verdicts of earlier runs: give them with --report-from")
    if args.report_from:
        rows = []
        for path in args.report_from:
            doc = json.loads(Path(path).read_text())
            rows += doc["rows"]
            args.k, args.model = doc["args"]["k"], doc["args"]["model"]
        report(rows, args)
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

    import pydrake.common  # noqa: F401

    logging.getLogger("drake").setLevel(logging.WARNING)
    from runtime.config.datasets import load_dataset
    from runtime.config.reader import atomic_write_bytes
    from runtime.config.tasks import load_task
    from runtime.mission.config import load_mission
    from runtime.progress import Progress
    from runtime.ranking.onnx_ranker import OnnxGraspRanker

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
    rows = []
    with tempfile.TemporaryDirectory(prefix="cograsp-bench-mission-") as tmp:
        os.environ["COGRASP_CACHE"] = tmp
        with Progress(len(situations), "situations") as bar:
            for n, s in enumerate(situations):
                rows.append(one_situation(s, ranker, args.k, args.seed + n, n % 2 == 0, cfg))
                atomic_write_bytes(args.out, json.dumps({"args": vars(args), "rows": rows}, indent=1,
                                                        default=float).encode())
                bar.update(1, note=f"{sum(r.get('solvable', False) for r in rows)} solvable")
    report(rows, args)
    return 0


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
    if "tried" not in row["ranked"] or "tried" not in row["random"]:
        raise ValueError(f"{row['situation']}: no verdicts recorded (a bench run from before they were kept)")
    streams = {c: [t for t in row[name]["tried"] if t["verdict"] != "start"]
               for c, name in (("R", "ranked"), ("Q", "random"))}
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


def _med(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def report(rows: list[dict], args) -> None:
    rows = [r for r in rows if "skipped" not in r]
    ranked = [r["ranked"] for r in rows]
    rand = [r["random"] for r in rows]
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
    clean = [r for r in solvable if r["ranked"].get("replay_clean")]
    print(f"transport in the twin (replay of the timed path): {len(clean)}/{len(solvable)} solvable situations "
          f"transported with no contact ({100 * len(clean) / max(len(solvable), 1):.0f} %; goal >= 95 %)")
    untimed = [(r["situation"], u) for r in rows for u in r["ranked"].get("untimed", [])]
    if untimed:
        print(f"  feasible pairs passed over, ranked order: no timing inside the planner's corridor ({len(untimed)};"
              f" the next ranked pair was planned):")
        for name, u in untimed[:8]:
            print(f"    {name} rank {u['rank']} pair {tuple(u['pair'])}: {u['why'][:120]}")
    # rows of runs before the accept (tenth session): the decided pair itself was not timed
    stopped = [r["situation"] for r in solvable if "timing_error" in r["ranked"]]
    if stopped:
        print(f"  decided but not timed within the planner's corridor ({len(stopped)}; the mission stops safely):"
              f" {', '.join(stopped)}")
    firsts = [r["ranked"]["replay_first"] for r in solvable if r["ranked"].get("replay_first")]
    for f in firsts[:8]:
        print(f"  first contact: {f}")


if __name__ == "__main__":
    sys.exit(main())
