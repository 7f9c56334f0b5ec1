"""E-stop benchmark: time from a published e-stop to the Dingo driver's ``platform/emergency_stop`` output, alone
and under a concurrent flood of junk payloads on the driver's keys, in the same run.

A Dingo-O driver (``cograsp driver dingo``) runs as its own process on a loopback deploy copy; a flooding process
publishes ``--flood`` junk payloads (default 30,000) as fast as it can, at REAL_TIME priority and express (the
e-stop's own lane), cycling through the kinds a driver refuses: undecodable bytes and unnamed payloads on the
e-stop key, setpoints from a session that owns nothing, wrong-type and undecodable setpoints, bad mocap samples.
This process (the tool that sends the e-stop, and the bridge's view of the platform) publishes the e-stop halfway
through each flood and measures, on its own monotonic clock, the time until the driver's ``std_msgs/Bool`` reaches
``<namespace>/platform/emergency_stop``. Baseline: the same e-stops, same processes, no flood. Goal: <= 20 ms under
the flood.

    .venv/bin/python bench/estop_flood.py [--rounds 8] [--flood 30000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
from cograsp.runtime.bus.keys import Keys, ros_emergency_stop
from cograsp.runtime.bus.liveliness import AliveWatch, declare_owner
from cograsp.runtime.bus.pubsub import ESTOP, Publisher
from cograsp.runtime.bus.session import open_session

GOAL_MS = 20.0


def child_flood(path: str, count: int) -> None:
    """Publish ``count`` junk payloads per line read from stdin; print MID halfway and END after the last."""
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    body = deploy.robot("robot1").base.mocap_body
    with open_session(deploy) as s:
        good_sp = m.encode(m.base_setpoint(1, time.time_ns(), 1.0, 2.0, 0.0), m.BASE_SETPOINT)
        kinds = [
            (keys.estop, b"\x00\x01", None),                                              # undecodable Bool
            (keys.estop, m.encode(m.bool_msg(False), m.BOOL)[:-1], None),                  # truncated release
            (keys.base_setpoint("robot1"), good_sp, f"application/cdr;{m.BASE_SETPOINT}"),  # foreign sender
            (keys.base_setpoint("robot1"), good_sp, None),                                 # unnamed type
            (keys.base_setpoint("robot1"), os.urandom(64), f"application/cdr;{m.BASE_SETPOINT}"),
            (keys.mocap_body(body), os.urandom(96), f"application/cdr;{m.MOCAP_BODY}"),
        ]
        pubs = [(s.declare_publisher(k, priority=zenoh.Priority.REAL_TIME, express=True,
                                     congestion_control=zenoh.CongestionControl.BLOCK), p, e) for k, p, e in kinds]
        time.sleep(0.5)
        print("READY", flush=True)
        for _line in sys.stdin:
            for i in range(count):
                pub, payload, enc = pubs[i % len(pubs)]
                pub.put(payload, encoding=enc) if enc else pub.put(payload)
                if i == count // 2:
                    print("MID", flush=True)
            print("END", flush=True)
        for p, _, _ in pubs:
            p.undeclare()


def _wait_line(p: subprocess.Popen, word: str) -> None:
    for line in p.stdout:
        if line.strip() == word:
            return
    raise RuntimeError(f"child ended before printing {word}")


def measure(path: Path, rounds: int, flood: int) -> dict[str, list[float]]:
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    exe = str(Path(sys.executable).parent / "cograsp")
    out: dict[str, list[float]] = {"alone": [], "flood": []}
    arrived: list[tuple[float, bool]] = []
    cond = threading.Condition()

    def on_platform(sample):
        t = time.monotonic()
        with cond:
            arrived.append((t, bool(m.decode(sample.payload.to_bytes(), m.BOOL).data)))
            cond.notify_all()

    drv = subprocess.Popen([exe, "driver", "dingo", "--deploy", str(path), "--robot", "robot1"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    fl = subprocess.Popen([sys.executable, __file__, "--child", str(path), str(flood)], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True)
    try:
        with open_session(deploy) as s:
            alive = AliveWatch(s, keys.alive_driver("robot1/base"))
            assert alive.wait(True, 20.0), "the Dingo driver never came up"
            sub = s.declare_subscriber(ros_emergency_stop(deploy.robot("robot1").base.namespace), on_platform)
            owner = declare_owner(s, keys, "estop")  # the driver takes the e-stop from its owners only
            pub = Publisher(s, keys.estop, m.BOOL, ESTOP)
            _wait_line(fl, "READY")
            time.sleep(0.2)  # the owner token reaches the driver
            engaged = False

            def one(case: str) -> None:
                nonlocal engaged
                engaged = not engaged
                with cond:
                    n = len(arrived)
                t0 = time.monotonic()
                pub.put(m.bool_msg(engaged))
                with cond:
                    ok = cond.wait_for(lambda: any(v == engaged for _, v in arrived[n:]), 10.0)
                    t1 = next((t for t, v in arrived[n:] if v == engaged), None) if ok else None
                out[case].append((t1 - t0) * 1000 if t1 is not None else float("inf"))

            for _ in range(rounds):
                time.sleep(0.2)
                one("alone")
            for _ in range(rounds):
                fl.stdin.write("go\n")
                fl.stdin.flush()
                _wait_line(fl, "MID")
                one("flood")
                _wait_line(fl, "END")
                time.sleep(1.0)  # let the driver drain the rest before the next round
            pub.close()
            owner.undeclare()
            sub.undeclare()
            alive.close()
    finally:
        fl.stdin.close()
        for p in (fl, drv):
            p.terminate()
            p.wait(10)
    return out


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child_flood(sys.argv[2], int(sys.argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=8, help="e-stops per case (alternately latched and released)")
    ap.add_argument("--flood", type=int, default=30_000, help="junk payloads per flood")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = write_free_port_copy(Path(tmp) / "deploy.yaml", fleet=f"bench{os.getpid()}")
        res = measure(path, args.rounds, args.flood)
    print(f"machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; e-stop to platform/emergency_stop [ms], "
          f"{args.rounds} e-stops per case")
    print(f"{'case':>24} {'median':>8} {'max':>8}")
    a, f = np.asarray(res["alone"]), np.asarray(res["flood"])
    print("each [ms]: alone " + " ".join(f"{v:.1f}" for v in a) + "; flood " + " ".join(f"{v:.1f}" for v in f))
    print(f"{'alone':>24} {np.median(a):8.2f} {a.max():8.2f}")
    print(f"{f'flood of {args.flood}':>24} {np.median(f):8.2f} {f.max():8.2f}")
    print(f"ratio flood / alone: median {np.median(f) / np.median(a):.1f}, max {f.max() / a.max():.1f}")
    ok = f.max() <= GOAL_MS
    print(f"goal max <= {GOAL_MS:g} ms under the flood: {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
