"""Lockstep on simulated time: what ``cograsp twin serve --sim-time`` costs per step, and how fast a simulated second
passes, while a follower in another process (a runtime's part: setpoints to all four devices every 20 ms and a
supervisor-like thread every 10 ms of simulated time, both taking part) holds the clock.

Baseline, measured in the same run: the same world stepped bare (physics and motor commands only, no bus, no IK;
``bench/twin_serve.py``'s). Prints the lockstep step's wall time against it, the steps at which the twin waited for
the follower, and the real-time factor (simulated seconds per wall second; the real-time loop runs at 1 by
construction).

    .venv/bin/python bench/sim_clock.py [--duration 10]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))


def follow(path: str, out) -> None:
    """The follower: a SimClock taking part with two threads, setpoints on simulated time until the twin stops."""
    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.keys import Keys
    from cograsp.runtime.bus.liveliness import declare_runtime
    from cograsp.runtime.bus.pubsub import SETPOINT, Publisher
    from cograsp.runtime.bus.session import open_session
    from cograsp.runtime.bus.sim_clock import ClockFollower
    from cograsp.runtime.bus.stamps import Stamper
    from cograsp.runtime.clock import SimClock

    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    s = open_session(deploy, "runtime")
    clock = SimClock()
    token = declare_runtime(s, keys)
    stop = clock.event()
    looks = [0]

    def supervisor() -> None:  # the supervisor's schedule: every 10 ms of simulated time
        with clock.attach():
            t_next = clock.now() + 0.01
            while not stop.wait(max(0.0, t_next - clock.now())):
                looks[0] += 1
                t_next += 0.01

    with clock.attach():
        follower = ClockFollower(s, keys, clock)
        follower.wait_started(60)
        sup = threading.Thread(target=supervisor, daemon=True)
        sup.start()
        pubs = [(Publisher(s, keys.base_setpoint(r.name), m.BASE_SETPOINT, SETPOINT),
                 Publisher(s, keys.arm_setpoint(r.name), m.ARM_SETPOINT, SETPOINT)) for r in deploy.robots]
        stamps = Stamper(clock=clock)
        ticks = 0
        t_wall = time.monotonic()
        t_next = clock.now()
        while not clock.released:  # until the twin stops; the streamer's schedule: every 20 ms
            t = clock.now()
            for k, (base, arm) in enumerate(pubs):
                st = stamps.next()
                x, y = (2.25, 1.63) if k == 0 else (0.75, 0.77)  # the default task's start positions
                base.put(m.base_setpoint(st.seq, st.ns, x + 0.05 * math.sin(t), y, 0.0, 0.05 * math.cos(t)))
                st = stamps.next()
                arm.put(m.arm_setpoint(st.seq, st.ns, m.MODE_TWIST, (0.0, 0.0, 0.03 * math.sin(2 * t)), (0, 0, 0)))
            ticks += 1
            t_next += 0.02
            clock.sleep(max(0.0, t_next - clock.now()))
            if time.monotonic() - t_wall > 600:
                break
        stop.set()
    out.put((ticks, looks[0]))
    token.undeclare()
    s.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="[s] of simulated time served")
    args = parser.parse_args()

    from twin_serve import bare_steps

    from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.backends.server import ServeOptions, TwinServer

    situation = load_task(ROOT / "configs/tasks/default.yaml").situation
    b50, b99 = bare_steps(situation, 5.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_free_port_copy(Path(tmp) / "deploy.yaml", fleet="benchclock")
        deploy = load_deploy(path)
        server = TwinServer(situation, deploy, ServeOptions(sim_time=True))
        q = mp.get_context("spawn").Queue()
        proc = mp.get_context("spawn").Process(target=follow, args=(str(path), q))
        proc.start()
        try:
            stats = server.run(args.duration)  # holds at t = 0 until the follower is there
        finally:
            server.close()  # the clock stops: the follower ends
            proc.join(30)
        ticks, looks = q.get(timeout=10) if not q.empty() else (0, 0)
    steps = stats.duration * stats.physics_rate
    per_step = stats.wall / steps
    print(f"lockstep    {stats.describe()}")
    print(f"follower    {ticks} setpoint ticks (4 setpoints each), {looks} supervisor looks")
    print(f"bare world  step p50 {1e3 * b50:.3f} ms, p99 {1e3 * b99:.3f} ms (physics and motor commands only)")
    print(f"ratio       lockstep wall time per step / bare step p50: {per_step / b50:.2f}x "
          f"({1e3 * per_step:.3f} ms per step, waits included); step work p50 {stats.step_p50 / b50:.2f}x")
    print(f"speed       {stats.duration / stats.wall:.2f} simulated s per wall s (the real-time loop: 1.00)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
