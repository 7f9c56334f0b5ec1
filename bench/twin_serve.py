"""Twin serve real-time loop: achieved physics, mocap, base-loop and arm-tick rates and the step-time headroom of
``cograsp twin serve`` on the default task, while a runtime in another process streams setpoints to all four
devices at 50 Hz (bases on slow circles, arms on small twists, so the IK runs every tick).

Baseline, measured in the same run: the same world stepped bare (physics and motor commands only, no bus, no IK).
Prints the serve loop's step time against it, the contact monitor's share of it, and the mocap rate the runtime
process received per body.

    .venv/bin/python bench/twin_serve.py [--duration 10]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def stream(path: str, duration: float, out) -> None:
    """The runtime's side: token, setpoints to every device at 50 Hz, mocap samples counted."""
    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.keys import Keys
    from cograsp.runtime.bus.liveliness import AliveWatch, declare_runtime
    from cograsp.runtime.bus.pubsub import SETPOINT, Publisher, Subscriber
    from cograsp.runtime.bus.session import open_session
    from cograsp.runtime.bus.stamps import Stamper

    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    s = open_session(deploy, "runtime")
    token = declare_runtime(s, keys)
    counts: dict[str, list[int]] = {}

    def on_body(msg, key, _t):
        c = counts.setdefault(key.rsplit("/", 1)[1], [0, 0])
        c[0] += 1
        c[1] += 0 if msg.valid else 1

    truth: dict[str, object] = {}
    subs = [Subscriber(s, keys.mocap_bodies, m.MOCAP_BODY, on_body),
            Subscriber(s, keys.prefix + "/twin/truth/*", m.MOCAP_BODY,
                       lambda msg, key, _t: truth.__setitem__(key.rsplit("/", 1)[1], msg))]
    watch = AliveWatch(s, keys.alive_driver("robot2/arm"))
    watch.wait(True, 30)
    while len(truth) < 2:
        time.sleep(0.01)
    centre = {r.name: truth[r.base.mocap_body].pose.pose.position for r in deploy.robots}
    pubs = {r.name: (Publisher(s, keys.base_setpoint(r.name), m.BASE_SETPOINT, SETPOINT),
                     Publisher(s, keys.arm_setpoint(r.name), m.ARM_SETPOINT, SETPOINT)) for r in deploy.robots}
    stamps = Stamper()
    for c in counts.values():
        c[:] = [0, 0]
    t0 = time.monotonic()
    next_t = t0
    while (t := time.monotonic() - t0) < duration:
        w = 2 * math.pi / 8.0  # one slow circle of 0.1 m every 8 s
        for name, (base, arm) in pubs.items():
            c = centre[name]
            st = stamps.next()
            base.put(m.base_setpoint(st.seq, st.ns, c.x + 0.1 * math.sin(w * t), c.y + 0.1 * (1 - math.cos(w * t)),
                                     0.0, 0.1 * w * math.cos(w * t), 0.1 * w * math.sin(w * t)))
            st = stamps.next()
            arm.put(m.arm_setpoint(st.seq, st.ns, m.MODE_TWIST, (0.0, 0.0, 0.03 * math.sin(2 * t)), (0, 0, 0)))
        next_t += 0.02
        time.sleep(max(0.0, next_t - time.monotonic()))
    wall = time.monotonic() - t0
    out.put({b: (c[0] / wall, c[1]) for b, c in counts.items()})
    token.undeclare()
    for x in subs:
        x.close()
    watch.close()
    s.close()


def bare_steps(situation, seconds: float) -> tuple[float, float]:
    """p50, p99 [s] of stepping the same world with its motor commands, nothing else."""
    import numpy as np

    from cograsp.sim_twin.backends.server import TwinServer  # noqa: F401  (same imports as the candidate)
    from cograsp.sim_twin.world import PHYSICS_HZ, TwinWorld

    with TwinWorld(situation) as w:
        pb, cid = w.pb, w.client_id
        times = []
        for _ in range(int(seconds * PHYSICS_HZ)):
            t = time.perf_counter()
            for r in w.robots:
                pb.setJointMotorControlArray(r.body, [r.base_x, r.base_y], pb.VELOCITY_CONTROL,
                                             targetVelocities=[0.0, 0.0], forces=[2000.0] * 2, physicsClientId=cid)
                pb.setJointMotorControlArray(r.body, list(r.arm), pb.POSITION_CONTROL, targetPositions=[0.0] * 6,
                                             forces=[40.0] * 6, physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            times.append(time.perf_counter() - t)
        return float(np.percentile(times, 50)), float(np.percentile(times, 99))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="[s] served under setpoints")
    args = parser.parse_args()

    from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.backends.server import ServeOptions, TwinServer

    situation = load_task(ROOT / "configs/tasks/default.yaml").situation
    b50, b99 = bare_steps(situation, 5.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_free_port_copy(Path(tmp) / "deploy.yaml", fleet="benchtwin")
        deploy = load_deploy(path)
        server = TwinServer(situation, deploy, ServeOptions())
        q = mp.get_context("spawn").Queue()
        proc = mp.get_context("spawn").Process(target=stream, args=(str(path), args.duration, q))
        proc.start()
        try:
            stats = server.run(args.duration + 4.0)  # start-up of the runtime process, then the streamed part
            received = q.get(timeout=10)
        finally:
            proc.join(10)
            server.close()
    print(f"serve loop  {stats.describe()}")
    print(f"bare world  step p50 {1e3 * b50:.3f} ms, p99 {1e3 * b99:.3f} ms (physics and motor commands only)")
    print(f"ratio       serve step / bare step: p50 {stats.step_p50 / b50:.2f}x, p99 {stats.step_p99 / b99:.2f}x")
    print(f"contacts    monitor (contacts each step, grippers each arm tick) p50 {1e3 * stats.contact_p50:.3f} ms,"
          f" p99 {1e3 * stats.contact_p99:.3f} ms: {stats.contact_p50 / stats.step_p50:.1%} of the step at p50,"
          f" {stats.contact_p99 / stats.period:.1%} of the period at p99")
    for body, (rate, invalid) in sorted(received.items()):
        print(f"runtime rx  {body}: {rate:.1f} Hz, {invalid} invalid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
