"""Approach benchmark: planning + timing of single-base approaches in the lab.

For ``--pairs`` candidate pairs (i, j) of the default task (seeded sample of grasp configurations whose bases keep
apart), both robots start at ``parking_places``: robot 1 drives to G_i with robot 2 parked, then robot 2 to G_j
with robot 1 standing at G_i. Each approach is planned twice, in the same run:

* cograsp: ``cograsp.runtime.mission.approach.plan_approach`` (straight Ruckig move when the segment is free, else GCS
  over cut Iris regions, timed with Ruckig within 90 % of the limits, every setpoint and chord checked);
* baseline: Dijkstra on the same 2 cm grid of free base centres (the C-space of the same obstacles), shortcut by
  line of sight, then one Ruckig point-to-point move per straight piece (stop at every corner), same limits.

Prints compute time and duration per method (median, p90, max), their ratios, the limit usage and what the
approaches spent of their ``ApproachBudget`` (grid cells, regions grown, convex solves). With ``--procedural K``
the same over situations of K scenes of the procedural family (``configs/datasets/procedural.yaml``, one situation
per scene, its first table and yaw), which no constant was tuned to; approaches that fail (no path: the object and
the parked robot can cut a room in two) or spend their budget are counted, not compared.

    .venv/bin/python bench/approach.py [--pairs 20] [--seed 0] [--task configs/tasks/default.yaml]
    .venv/bin/python bench/approach.py --procedural 8 --pairs 4
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def grid_baseline(situation, p_start, p_goal, other_base, limits):
    """(compute [s], duration [s], length [m], positions (n, 2)) of the grid path + stop-and-go Ruckig moves."""
    from cograsp.runtime.mission.approach import approach_obstacles, check_path
    from cograsp.runtime.mission.approach_regions import ApproachRegionBuilder, coarse_path
    from cograsp.runtime.timing.point_to_point import move

    t0 = time.perf_counter()
    obstacles = approach_obstacles(situation, other_base=other_base)
    builder = ApproachRegionBuilder(situation.scene, [o.cspace for o in obstacles[len(situation.scene.obstacles):]])
    path = coarse_path(builder, np.asarray(p_start, float), np.asarray(p_goal, float)).points
    if path is None:
        return None
    polys = builder.obstacle_polygons

    def visible(a, b):
        return not any(p.intersects_segments(a[None], b[None])[0] for p in polys)

    corners, k = [path[0]], 0
    while k < len(path) - 1:  # greedy line of sight: the farthest path point still visible
        nxt = k + 1
        for m in range(len(path) - 1, k + 1, -1):
            if visible(path[k], path[m]):
                nxt = m
                break
        corners.append(path[nxt])
        k = nxt
    moves = [move(a, b, limits) for a, b in zip(corners[:-1], corners[1:])]
    q = np.vstack([moves[0].q] + [m.q[1:] for m in moves[1:]])
    compute = time.perf_counter() - t0
    check = check_path(situation, obstacles, q)
    if check.collisions:  # the grid's first or last step (to the exact start or goal) clipped an obstacle
        return None
    return compute, (len(q) - 1) / 50.0, float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()), q


def pick_pairs(situation, count: int, seed: int) -> list[tuple[int, int]]:
    from cograsp.runtime.geometry.convex import batch_distances
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates

    cands = sample_grasp_candidates(situation)
    clear = situation.robots.base.clearance_polygon().vertices
    rng = np.random.default_rng(seed)
    pairs: list[tuple[int, int]] = []
    while len(pairs) < count:
        i, j = (int(x) for x in rng.choice(cands.m, 2, replace=False))
        pi, pj = cands.p_world_base[i], cands.p_world_base[j]
        if cands.grasp_index[i] == cands.grasp_index[j]:
            continue
        if batch_distances((clear + pi)[None], clear + pj)[0] <= 0.0:  # footprints with margins must not touch
            continue
        pairs.append((i, j))
    return pairs


def summary(x) -> str:
    x = np.asarray(x)
    return f"median {np.median(x):.3f}  p90 {np.percentile(x, 90):.3f}  max {x.max():.3f}"


def situations(args):
    """(name, situation) pairs: the task, or one situation of each of the first ``--procedural`` scenes."""
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.scene.tasks import load_task

    if not args.procedural:
        return [(args.task, load_task(args.task).situation)]
    ds = load_dataset(ROOT / "configs/datasets/procedural.yaml")
    per_scene = len(ds) // ds.n_scenes
    return [(f"procedural[{k * per_scene}]", ds.situation(k * per_scene)) for k in range(args.procedural)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default=str(ROOT / "configs/tasks/default.yaml"))
    ap.add_argument("--procedural", type=int, default=0, metavar="K",
                    help="K scenes of the procedural family instead of the task")
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.approach import ApproachBudget, parking_places, plan_approach
    from cograsp.runtime.mission.errors import BudgetExceeded, StageError
    from cograsp.runtime.progress import Progress
    from cograsp.runtime.timing.limits import base_limits

    budget = ApproachBudget()
    rows, failed, over, t_parking, slowest = [], 0, 0, [], (0.0, "")
    scenes = situations(args)
    with Progress(2 * args.pairs * len(scenes), "approaches") as bar:
        for name, situation in scenes:
            limits = base_limits(situation.robots)
            t0 = time.perf_counter()
            parked = parking_places(situation)
            t_parking.append(time.perf_counter() - t0)
            bases = sample_grasp_candidates(situation).p_world_base
            for i, j in pick_pairs(situation, args.pairs, args.seed):
                for start, goal, other in ((parked[0], bases[i], parked[1]), (parked[1], bases[j], bases[i])):
                    t0 = time.perf_counter()
                    try:
                        plan = plan_approach(situation, start, goal, other_base=other, limits=limits, budget=budget)
                    except BudgetExceeded:
                        over += 1
                        bar.update(1, note="over budget")
                        continue
                    except StageError:
                        failed += 1
                        bar.update(1, note="no path")
                        continue
                    finally:
                        slowest = max(slowest, (time.perf_counter() - t0, name))
                    base = grid_baseline(situation, start, goal, other, limits)
                    rows.append((plan, base))
                    bar.update(1, note=plan.method)
    both = [r for r in rows if r[1] is not None]  # compared where the baseline found a collision-free path
    ours, base = [r[0] for r in both], [r[1] for r in both]
    all_ours = [r[0] for r in rows]
    where = args.task if not args.procedural else f"{len(scenes)} procedural scenes"
    print(f"{where}: {len(rows) + failed + over} approaches for {args.pairs} pairs each (seed {args.seed}); "
          f"{failed} without a path, {over} over budget; parking places in {summary(t_parking)} s; slowest "
          f"approach {slowest[0]:.2f} s ({slowest[1]})")
    methods = {m: sum(p.method == m for p in all_ours) for m in ("straight", "polyline", "gcs", "gcs-graph")}
    print("methods: " + ", ".join(f"{n} {m}" for m, n in methods.items()) + f"; regions grown in total "
          f"{sum(p.grown for p in all_ours)}; baseline collision-free on {len(both)} of {len(rows)}")
    work = {u: max(p.work.get(u, 0) for p in all_ours) for u in ("grid_cells", "regions_grown", "solves")}
    print(f"budget spent (max over approaches): {work['grid_cells']:.0f} of {budget.grid_cells} grid cells, "
          f"{work['regions_grown']:.0f} of {budget.regions_grown} regions grown, {work['solves']:.0f} of "
          f"{budget.solves} solves; most regions given to GCS {max(p.regions for p in all_ours)}")
    c_ours, c_base = [p.compute_time for p in ours], [b[0] for b in base]
    d_ours, d_base = [p.duration for p in ours], [b[1] for b in base]
    print(f"compute [s]  cograsp  {summary(c_ours)}   (first approach {all_ours[0].compute_time:.3f})")
    print(f"compute [s]  grid     {summary(c_base)}")
    print(f"duration [s] cograsp  {summary(d_ours)}   total {sum(d_ours):.1f}")
    print(f"duration [s] grid     {summary(d_base)}   total {sum(d_base):.1f}")
    print(f"length [m]   cograsp  total {sum(p.length for p in ours):.1f}   grid total {sum(b[2] for b in base):.1f}")
    print(f"ratio cograsp / grid: compute (medians) {statistics.median(c_ours) / statistics.median(c_base):.2f}, "
          f"duration (totals) {sum(d_ours) / sum(d_base):.2f}")
    use = np.array([tuple(p.usage) for p in all_ours])
    print(f"limit usage (max over approaches) v {use[:, 0].max():.2f} a {use[:, 1].max():.2f} j {use[:, 2].max():.2f};"
          f" smallest clearance {min(p.check.clearance for p in all_ours) * 1000:.1f} mm, collisions "
          f"{sum(p.check.collisions for p in all_ours)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
