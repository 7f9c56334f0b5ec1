"""The mission's pair order: the ranked pairs screened by the planner's start checks, as ``pair_order`` does it
(one vectorised mask over every pair) against the baseline it replaced, in the same run (the scalar
``check_start`` per pair, in rank order, until ``max_screened`` pairs are kept).

Most pairs fail the start checks (both robots on one grasp point, bases overlapping): the baseline ran
``check_start`` on up to every pair of the situation, m (m - 1) / 2 of them, before the first planner call.
Both orders are asserted identical; the ranking itself (the model's inputs and onnxruntime) is timed apart and is
in both.

    .venv/bin/python bench/pair_order.py [--repeats 5] [--max-screened 400 2000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

SITUATIONS = ("generalisation/triangle/table_6/yaw+0.000", "generalisation/t_panel/table_1/yaw+0.628",
              "generalisation/asymmetric_panel/table_5/yaw-1.885")


def baseline_order(situation, candidates, ranked: np.ndarray, k: int, per_grasp_pair: int | None) -> np.ndarray:
    """The order as it was built before: ``check_start`` pair by pair, in rank order."""
    from cograsp.runtime.planning.formation import check_start

    kept, deferred, seen = [], [], {}
    g = candidates.grasp_index
    for i, j in np.asarray(ranked, dtype=int):
        if len(kept) == k:
            break
        i, j = int(i), int(j)
        if not check_start(situation, candidates, i, j).ok:
            continue
        key = (min(int(g[i]), int(g[j])), max(int(g[i]), int(g[j])))
        seen[key] = seen.get(key, 0) + 1
        (deferred if per_grasp_pair is not None and seen[key] > per_grasp_pair else kept).append((i, j))
    return np.array((kept + deferred)[:k], dtype=int).reshape(-1, 2)


def rank_all(ranker, situation, candidates) -> np.ndarray:
    """Every pair in the ranker's order, (m (m - 1) / 2, 2): the model's inputs built, then onnxruntime."""
    from cograsp.runtime.ranking.sample import sample_from_situation

    return ranker.rank(sample_from_situation(situation, candidates), candidates.m * (candidates.m - 1) // 2).pairs


def _best(repeats: int, fn, *args, **kwargs) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(*args, **kwargs)
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of each; the fastest is reported (default 5)")
    ap.add_argument("--max-screened", type=int, nargs="+", default=[400, 2000])
    args = ap.parse_args(argv)

    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.mission.decide import pair_order
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.scene.tasks import load_task
    cfg = load_mission("default")
    ranker = OnnxGraspRanker(cfg.model)
    by_name = {s.name: s for s in load_dataset(ROOT / "configs/datasets/generalisation.yaml").situations()}
    situations = [load_task(ROOT / "configs/tasks/default.yaml").situation] + [by_name[n] for n in SITUATIONS]
    print(f"pair order, fastest of {args.repeats} (this machine); model {Path(cfg.model).name}, per_grasp_pair "
          f"{cfg.per_grasp_pair}")
    print(f"{'situation':<50} {'m':>4} {'pairs':>6} {'screened':>8} {'ranking':>9} {'baseline':>9} {'new':>8}"
          f" {'ratio':>6}")
    ratios = []
    for s in situations:
        cands = sample_grasp_candidates(s)
        n_pairs = cands.m * (cands.m - 1) // 2
        ranking = _best(args.repeats, rank_all, ranker, s, cands)   # the model's inputs built and every pair ranked
        ranked = rank_all(ranker, s, cands)
        for k in args.max_screened:
            new, _ = pair_order(s, cands, k, "ranked", ranker, per_grasp_pair=cfg.per_grasp_pair)
            old = baseline_order(s, cands, ranked, k, cfg.per_grasp_pair)
            np.testing.assert_array_equal(new, old)
            t_new = _best(args.repeats, pair_order, s, cands, k, "ranked", ranker, per_grasp_pair=cfg.per_grasp_pair)
            # the baseline's total is its screening plus the same ranking call
            t_old = ranking + _best(args.repeats, baseline_order, s, cands, ranked, k, cfg.per_grasp_pair)
            ratios.append(t_old / t_new)
            print(f"{s.name:<50} {cands.m:>4} {n_pairs:>6} {k:>8} {ranking * 1e3:>7.1f}ms {t_old * 1e3:>7.1f}ms"
                  f" {t_new * 1e3:>6.1f}ms {t_old / t_new:>5.1f}x")
    print(f"baseline / new: median {statistics.median(ratios):.1f}x, min {min(ratios):.1f}x; orders identical")
    return 0


if __name__ == "__main__":
    sys.exit(main())
