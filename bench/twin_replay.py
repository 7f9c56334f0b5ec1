"""Twin replay speed: a 15 s replay of the default task's pair (42, 116) at 240 Hz physics, on one core.

Prints the real-time factor (trajectory seconds per wall second; goal >= 10) and, as a baseline measured in the same
run, the same replay with the arm IK solved at every physics step instead of at the 60 Hz control ticks.

    .venv/bin/python bench/twin_replay.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

DURATION = 15.0  # [s] of trajectory
PHYSICS_HZ = 240.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core, as the goal says


    from cograsp.runtime.drake_log import quiet_drake

    quiet_drake()
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.replay import CONTROL_HZ, grasp_indices_of, replay

    situation = load_task(ROOT / "configs/tasks/default.yaml").situation
    result = CooperativePlanner(situation).plan_pair(42, 116)
    if not result.feasible:
        print(f"pair (42, 116) is not feasible ({result.reason}); nothing to time")
        return 1
    grasps = grasp_indices_of(situation, result.formation.p_object_grasp)

    def timed(control_hz: float) -> tuple[float, bool]:
        walls, clean = [], True
        for _ in range(args.repeats):
            r = replay(situation, result.chain, grasps, physics_hz=PHYSICS_HZ, control_hz=control_hz,
                       duration=DURATION)
            walls.append(r.wall_time)
            clean &= r.clean
        return statistics.median(walls), clean

    wall, clean = timed(CONTROL_HZ)
    naive, naive_clean = timed(PHYSICS_HZ)
    print(f"twin replay, default task pair (42, 116), {DURATION:g} s at {PHYSICS_HZ:g} Hz physics, one core,"
          f" median of {args.repeats}")
    print(f"  control {CONTROL_HZ:g} Hz (shipped): {wall:6.3f} s wall  {DURATION / wall:6.1f}x real time"
          f"  clean={clean}")
    print(f"  IK every physics step (baseline): {naive:6.3f} s wall  {DURATION / naive:6.1f}x real time"
          f"  clean={naive_clean}")
    print(f"  speed-up over the baseline: {naive / wall:.2f}x; goal >= 10x real time: "
          f"{'met' if DURATION / wall >= 10 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
