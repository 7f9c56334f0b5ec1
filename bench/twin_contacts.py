"""Cost of the twin's contact monitor (``TwinServer.check_contacts``) per physics step, on the default task's world
with both grippers on their handles (pair (42, 116)), against the physics step itself measured in the same run.

    .venv/bin/python bench/twin_contacts.py [--steps 4800]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

PAIR = (42, 116)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4800)
    args = parser.parse_args()

    from cograsp.runtime.arm.poses import grasp_heights, grasp_targets
    from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.backends.server import ServeOptions, TwinServer

    sit = load_task(ROOT / "configs/tasks/default.yaml").situation
    cand = sample_grasp_candidates(sit)
    bases = np.array([cand.p_world_base[k] for k in PAIR])
    grasps = tuple(int(cand.grasp_index[k]) for k in PAIR)
    with tempfile.TemporaryDirectory() as tmp:
        deploy = load_deploy(write_free_port_copy(Path(tmp) / "deploy.yaml", fleet="benchcontacts"))
        server = TwinServer(sit, deploy, ServeOptions(bases=tuple(map(tuple, bases))))
        try:
            w = server.world
            targets = grasp_targets(sit, sit.T_world_object_start, bases, grasps, grasp_heights(sit).rest)
            for r, robot in enumerate(w.robots):  # grippers on their handles: the gripper checks do real work
                res = server.ik.solve(targets[r].p_arm_tool, targets[r].R_arm_tool, server.q_home)
                w.set_robot(robot, bases[r], res.q, finger_gap=0.02)
                w.p.setJointMotorControlArray(robot.body, list(robot.arm), w.pb.POSITION_CONTROL,
                                              targetPositions=list(res.q), forces=[40.0] * 6)
            times = {"physics step (baseline)": [], "solver contacts (every step)": [],
                     "solver contacts + grippers (arm ticks)": []}
            rows = list(times.values())
            for k in range(args.steps):
                t0 = time.perf_counter()
                w.p.stepSimulation()
                t1 = time.perf_counter()
                server.check_contacts(k * w.dt, grippers=False)
                t2 = time.perf_counter()
                server.check_contacts(k * w.dt, grippers=True)
                t3 = time.perf_counter()
                for row, dt in zip(rows, (t1 - t0, t2 - t1, t3 - t2)):
                    row.append(dt)
            points = len(w.p.getContactPoints())
            reported = server.contacts()
        finally:
            server.close()
    p50 = {k: float(np.percentile(v, 50)) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k:40s} p50 {1e3 * p50[k]:.4f} ms  p99 {1e3 * float(np.percentile(v, 99)):.4f} ms")
    base, every, tick = p50.values()
    per_step = every + (tick - every) * server.options.arm_rate / server.options.physics_hz
    period = 1.0 / server.options.physics_hz
    print(f"amortised monitor {1e3 * per_step:.4f} ms per step: {per_step / base:.2f}x the physics step, "
          f"{per_step / period:.1%} of the {1e3 * period:.3f} ms period; {points} solver contact points per step; "
          f"{len(reported)} reported")
    return 0


if __name__ == "__main__":
    sys.exit(main())
