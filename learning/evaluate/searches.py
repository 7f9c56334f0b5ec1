"""The searches a mission run recorded, replayed and compared: what a search order finds within k pairs (the k
curve), mixed orders (``mixed_search``), and two runs situation by situation with exact sign tests
(``paired_outcome``, ``versus_report``).

A run is a JSON file ``{"args": {"k", "model", "max_screened"}, "rows": [...]}`` with one row per situation: its
name, ``solvable``, and per search order (``ranked``, ``random``) ``feasible``, ``planner_calls``, ``tried`` (the
verdicts in search order: ``{"rank", "pair", "verdict", "s"}``), ``replay_clean`` and ``latency_s`` [s];
``bench/mission.py`` writes them and reports them through this module.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import NamedTuple

import numpy as np


def load_runs(paths: list[str]) -> tuple[list[dict], int, str]:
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
    ``cograsp.runtime.mission.decide``), or when the pattern's orders run out. Exact while no pair was feasible before,
    since the planner's verdicts do not depend on the order until a verified path can be borrowed.
    Returns (found, pairs searched before it, planner seconds)."""
    from cograsp.runtime.mission.decide import is_search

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
              f"{median_of(found) if found else float('nan'):.0f}; planner time {sum(s for _, _, s in runs):.0f} s")


class KCurvePoint(NamedTuple):
    """What one order found within ``k`` searched pairs: situations ``found``, ``clean`` (ranked order: the pair it
    found replayed with no contact), ``short`` (not found, and the longest recorded search was cut by its run's
    smaller k: unknown), and the decision latencies [s] of the situations found (ranked order)."""

    k: int
    found: int
    clean: int
    short: int
    latencies: list[float]


def longest_searches(rows: list[dict], order: str) -> dict[str, dict]:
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
    best = longest_searches(rows, order)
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
    from cograsp.runtime.mission.decide import is_search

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
              f"        {median_of(lat):7.2f} s {p90:6.1f} s | {rq.found:>12} | {rk.short}, {rq.short}")
    for order in ("ranked", "random"):
        misses = [r for r in longest_searches(rows, order).values() if not r[order]["feasible"]]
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

    from cograsp.runtime.viz.scene_plot import save_figure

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
    k_a, k_b = ({r["k"] for r in rows if "k" in r} for rows in (rows_a, rows_b))
    if k_a != k_b:
        raise ValueError(f"run B used k = {', '.join(map(str, sorted(k_b)))}, run A k = "
                         f"{', '.join(map(str, sorted(k_a)))}: compare runs with the same k")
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
              f"{median_of([x for x, _ in ranks]):.0f} vs B {median_of([y for _, y in ranks]):.0f}; fewer calls:"
              f" A {wins_a}, B {wins_b}, tied {len(ranks) - wins_a - wins_b}"
              f" (sign test p = {sign_test(wins_a, wins_b):.2f})")


def median_of(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")
