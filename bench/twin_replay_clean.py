"""How many planner-verified pairs replay clean in the twin: plan a seeded, spread-out sample of a task's pairs
until N are feasible (pairs whose candidate rows are within 8 of a kept one are skipped, so the sample is not one
formation), replay each (``cograsp.sim_twin.replay``) and print the verdicts, the contacts and a count per kind.

The trajectories are kept in ``--cache`` (npz), so the same pairs can be replayed by another checkout (a before /
after comparison: run this script with the other checkout's interpreter, whose ``cograsp`` is that tree).

    .venv/bin/python bench/twin_replay_clean.py configs/tasks/default.yaml --pairs 8 --cache out/pairs_default.npz
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def find_pairs(situation, want: int, tries: int, seed: int) -> dict[str, np.ndarray]:
    from cograsp.runtime.grasping.heuristics import pairs_by_grasp_separation
    from cograsp.runtime.planning.formation import check_start
    from cograsp.runtime.planning.planner import CooperativePlanner

    planner = CooperativePlanner(situation)
    pairs = [p for p in pairs_by_grasp_separation(planner.candidates) if check_start(situation, planner.candidates,
                                                                                     *p).ok]
    order = [pairs[k] for k in np.random.default_rng(seed).permutation(len(pairs))[:tries]]
    kept: list[tuple[int, int]] = []
    out: dict[str, np.ndarray] = {}
    for i, j in order:
        i, j = int(i), int(j)
        if any(abs(i - a) + abs(j - b) < 8 for a, b in kept):
            continue
        r = planner.plan_pair(i, j)
        if r.feasible:
            kept.append((i, j))
            out[f"{i}_{j}_cp"], out[f"{i}_{j}_h"] = r.chain.control_points, np.asarray(r.chain.h)
            out[f"{i}_{j}_g"] = np.asarray(r.formation.p_object_grasp)
            if len(kept) >= want:
                break
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("--pairs", type=int, default=8, help="feasible pairs to replay")
    parser.add_argument("--tries", type=int, default=3000, help="pairs planned at most")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", type=Path, help="npz of planned trajectories: read if it exists, else written")
    args = parser.parse_args()


    from cograsp.runtime.drake_log import quiet_drake

    quiet_drake()
    from cograsp.runtime.config.reader import atomic_write_bytes
    from cograsp.runtime.planning.bezier import Chain
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.replay import grasp_indices_of, replay

    situation = load_task(args.task).situation
    if args.cache and args.cache.is_file():
        saved = dict(np.load(args.cache))
    else:
        t0 = time.perf_counter()
        saved = find_pairs(situation, args.pairs, args.tries, args.seed)
        print(f"planned: {len(saved) // 3} feasible pairs in {time.perf_counter() - t0:.0f} s")
        if args.cache:
            import io

            buf = io.BytesIO()
            np.savez(buf, **saved)
            atomic_write_bytes(args.cache, buf.getvalue())
    keys = sorted({k.rsplit("_", 1)[0] for k in saved})
    clean, kinds = 0, collections.Counter()
    for key in keys:
        chain = Chain(saved[key + "_cp"], float(saved[key + "_h"]))
        grasps = grasp_indices_of(situation, saved[key + "_g"])
        report = replay(situation, chain, grasps)
        clean += report.clean
        print(f"pair ({key.replace('_', ', ')}) grasps {grasps}: {'clean' if report.clean else 'NOT clean'}"
              f" ({chain.duration:.1f} s, max grasp error {1e3 * report.max_grasp_error:.1f} mm)")
        for e in report.events:
            print("   ", e.describe())
            kinds[e.kind] += 1
    print(f"{situation.name}: {clean} of {len(keys)} clean; contacts by kind: {dict(kinds.most_common())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
