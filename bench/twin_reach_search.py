"""The twin arm's reach search in its real-time loop: time per control tick while a pose stream starts a reach the
way the mission's does (from home, the first goals refused as a posture change: the palm turned off the object).

Measured: ``TwinArm.control`` as the twin's loop calls it, one goal per tick (50 Hz), the search taking at most
one IK solve per tick. Baseline, in the same run: the same arm and stream with each search run to its end within
its tick (what the twin did before). Prints per-tick p50 / p99 / max, the ticks over 20 ms, and where the arm
ended.

    .venv/bin/python bench/twin_reach_search.py [--seconds 4]
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

RATE = 50.0  # [Hz] the mission's setpoints and the twin's arm ticks (one new goal per tick)


def arm_at_home(cls, ik):
    """A ``cls`` (a ``TwinArm``) at the twin's home posture without its bus or world: only its control ticks run."""
    from cograsp.runtime.arm.poses import HOME_TOOL
    from cograsp.runtime.bus.deploy import load_deploy

    cfg = load_deploy(ROOT / "configs/deploy/loopback.yaml").robot("robot1").arm
    return cls.detached(cfg, ik, ik.solve_grasp(np.array(HOME_TOOL)).q)


def goal_stream(seconds: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Goals of a reach from home to a grasp 0.5 m out at 60 degrees, an arc about the arm's axis as the mission's
    reach, every pose with the grasp's orientation (outward normal +x in the arm frame: the palm turned away)."""
    from cograsp.runtime.arm.poses import HOME_TOOL, grasp_tool_rotation

    n = int(seconds * RATE)
    home = np.array(HOME_TOOL)
    r0, b0, z0 = math.hypot(home[0], home[1]), 0.0, home[2]
    r1, b1, z1 = 0.50, math.radians(60.0), 0.40
    u = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, n))  # at rest at both ends
    out = []
    for s in u:
        r, b, z = r0 + s * (r1 - r0), b0 + s * (b1 - b0), z0 + s * (z1 - z0)
        p = np.array([r * math.cos(b), r * math.sin(b), z])
        out.append((p, grasp_tool_rotation(p, np.array([1.0, 0.0]))))
    hold = out[-1]
    return out + [hold] * int(2 * RATE)  # then the goal stays: the arm gets there


def run(arm, goals) -> tuple[np.ndarray, float]:
    """Per-tick control time [s] (n,) and the final tool distance from the last goal [m]."""
    from cograsp.runtime.arm import gen3lite

    times = []
    for goal in goals:
        arm.goal = goal
        t0 = time.perf_counter()
        arm.control(1.0 / RATE)
        times.append(time.perf_counter() - t0)
    p_end = gen3lite.tool_pose(arm.q_to)[:3, 3]
    return np.array(times), float(np.linalg.norm(p_end - goals[-1][0]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="length of the reach's goal stream [s] (default 4)")
    args = ap.parse_args()
    from cograsp.sim_twin.arm_ik import ArmIk
    from cograsp.sim_twin.backends.arm import TwinArm

    logging.basicConfig(level=logging.ERROR)

    class WholeSearchPerTick(TwinArm):
        """The baseline: a search runs to its end in the tick that starts it."""

        def _reach_search(self, goal):
            search = TwinArm._reach_search(self, goal)
            while True:
                try:
                    next(search)
                except StopIteration as done:
                    return done.value
            yield  # a generator, as the loop expects

    ik = ArmIk(random_restarts=0)  # as the live twin
    goals = goal_stream(args.seconds)
    rows = {}
    for name, cls in (("whole search per tick (baseline)", WholeSearchPerTick), ("one IK solve per tick", TwinArm)):
        rows[name] = run(arm_at_home(cls, ik), goals)
    print(f"{len(goals)} control ticks at {RATE:g} Hz, one new goal each ({args.seconds:g} s of reach, 2 s held)")
    print(f"{'':36s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'ticks > 20 ms':>14s} {'end error mm':>13s}")
    for name, (t, err) in rows.items():
        print(f"{name:36s} {1e3 * np.median(t):8.2f} {1e3 * np.percentile(t, 99):8.2f} {1e3 * t.max():8.2f} "
              f"{int(np.sum(t > 0.020)):14d} {1e3 * err:13.1f}")
    (tb, _), (tn, _) = rows.values()
    print(f"max tick, baseline / one solve per tick: {tb.max() / tn.max():.2f}x; "
          f"total IK time ratio {tb.sum() / tn.sum():.2f}x")


if __name__ == "__main__":
    main()
