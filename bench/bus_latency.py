"""Bus benchmark: setpoint latency and loss between two processes on loopback, and the time from the
last setpoint to the hardware stop command.

1. Latency: a second process publishes 4 setpoint streams (base and arm of both robots) at 50 Hz and at 200 Hz;
   this process receives them. Candidate: cograsp's typed stack (CDR ``BaseSetpoint``/``ArmSetpoint``, REAL_TIME
   priority, express, decoding and validation in the subscriber). Baseline, same run and same streams: bare Zenoh
   with default QoS and a 16-byte payload (seq, stamp). One-way latency = arrival - the sender's stamp (both
   ``time.time_ns`` on one machine). Goal: p99 <= 5 ms, no loss.
2. Stop: a Dingo-O driver and the mocap driver (mock backend) run as their own processes; a runtime process sends
   setpoints in bursts and falls silent after each; this process sees the bridge's ``cmd_vel`` and measures the
   time from the last setpoint's arrival to the first zero twist. Then the runtime is SIGKILLed (liveliness path).
   Goal: <= 150 ms.

    .venv/bin/python bench/bus_latency.py [--seconds 5] [--bursts 8]
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
from cograsp.runtime.bus.keys import Keys, ros_cmd_vel
from cograsp.runtime.bus.liveliness import AliveWatch, declare_runtime, declare_token
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher, Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.stamps import Stamper

ROBOTS = ("robot1", "robot2")
RAW = struct.Struct("<QQ")  # seq, stamp [ns]


def _streams(keys: Keys) -> list[tuple[str, str]]:
    return [(keys.base_setpoint(r), m.BASE_SETPOINT) for r in ROBOTS] + \
        [(keys.arm_setpoint(r), m.ARM_SETPOINT) for r in ROBOTS]


# -- the sending process --------------------------------------------------------------------------------------------
def child_stream(path: str, variant: str, rate: float, seconds: float) -> None:
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    session = open_session(deploy, "runtime")
    ready = AliveWatch(session, keys.alive_driver("mocap"))  # the receiver's token
    assert ready.wait(True, 10.0), "receiver never appeared"
    if variant == "typed":
        pubs = [(Publisher(session, k, t, SETPOINT), t, Stamper()) for k, t in _streams(keys)]
    else:
        pubs = [(session.declare_publisher(k), None, Stamper()) for k, _ in _streams(keys)]
    time.sleep(0.3)  # let the subscriptions reach us
    period = 1.0 / rate
    n = int(round(seconds * rate))
    next_t = time.monotonic()
    for _ in range(n):
        for pub, msgtype, stamper in pubs:
            st = stamper.next()
            if msgtype == m.BASE_SETPOINT:
                pub.put(m.base_setpoint(st.seq, st.ns, 1.0, 2.0, 0.0, 0.1, 0.0, 0.0))
            elif msgtype == m.ARM_SETPOINT:
                pub.put(m.arm_setpoint(st.seq, st.ns, m.MODE_TWIST, (0.1, 0, 0), (0, 0, 0.2), gripper=0.5))
            else:
                pub.put(RAW.pack(st.seq, time.time_ns()))
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    print(f"SENT {n}", flush=True)
    time.sleep(0.5)
    for pub, msgtype, _ in pubs:
        pub.close() if msgtype else pub.undeclare()
    ready.close()
    session.close()


def child_bursts(path: str, bursts: int, burst_s: float, gap_s: float) -> None:
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    session = open_session(deploy, "runtime")
    token = declare_runtime(session, keys)
    drv = AliveWatch(session, keys.alive_driver("robot1/base"))
    assert drv.wait(True, 15.0), "driver never appeared"
    pub = Publisher(session, keys.base_setpoint("robot1"), m.BASE_SETPOINT, SETPOINT)
    stamps = Stamper()
    time.sleep(0.3)
    for b in range(bursts + 1):  # the last burst never ends: the parent kills us during it
        t_end = time.monotonic() + (burst_s if b < bursts else 1e9)
        if b == bursts:
            print("FOREVER", flush=True)
        while time.monotonic() < t_end:
            st = stamps.next()
            pub.put(m.base_setpoint(st.seq, st.ns, 1.5, 2.0, 0.0))
            time.sleep(0.02)
        print(f"BURST {b}", flush=True)
        time.sleep(gap_s)
    token.undeclare()
    session.close()


# -- the measuring process ------------------------------------------------------------------------------------------
def _spawn(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_line(p: subprocess.Popen, prefix: str) -> str:
    for line in p.stdout:
        if line.startswith(prefix):
            return line
    raise RuntimeError(f"child ended before printing {prefix}")


def measure_latency(path: Path, variant: str, rate: float, seconds: float) -> dict:
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    lat: list[float] = []
    seqs: dict[str, set[int]] = {k: set() for k, _ in _streams(keys)}
    lock = threading.Lock()
    with open_session(deploy, "mocap") as session:
        subs = []
        if variant == "typed":
            def on(msg, key, _t):
                now = time.time_ns()
                with lock:
                    lat.append((now - m.stamp_ns(msg.header)) / 1e6)
                    seqs[key].add(msg.seq)
            subs = [Subscriber(session, k, t, on) for k, t in _streams(keys)]
        else:
            def on_raw(sample):
                now = time.time_ns()
                seq, ns = RAW.unpack(sample.payload.to_bytes())
                with lock:
                    lat.append((now - ns) / 1e6)
                    seqs[str(sample.key_expr)].add(seq)
            subs = [session.declare_subscriber(k, on_raw) for k, _ in _streams(keys)]
        token = declare_token(session, keys.alive_driver("mocap"))
        child = _spawn([sys.executable, __file__, "--child", "stream", str(path), variant, str(rate), str(seconds)])
        n = int(_wait_line(child, "SENT").split()[1])
        time.sleep(0.3)
        child.wait(10)
        token.undeclare()
        for s in subs:
            s.close() if variant == "typed" else s.undeclare()
    a = np.asarray(lat)
    expected = n * len(seqs)
    got = sum(len(v) for v in seqs.values())
    missing = {k.rsplit("/", 3)[-3] + "/" + k.rsplit("/", 2)[-2]: sorted(set(range(1, n + 1)) - v)[:5]
               for k, v in seqs.items() if len(v) < n}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max()),
            "lost": expected - got, "sent": expected, "missing": missing}


def measure_stop(path: Path, bursts: int) -> dict:
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    exe = str(Path(sys.executable).parent / "cograsp")
    rx_setpoints: list[float] = []
    zeros: list[float] = []
    lock = threading.Lock()
    procs = [_spawn([exe, "driver", dev, "--deploy", str(path)]) for dev in ("dingo", "mocap")]
    try:
        with open_session(deploy) as session:
            def on_sp(msg, key, t):
                with lock:
                    rx_setpoints.append(t)

            def on_cmd(sample):
                t = time.monotonic()
                tw = m.decode(sample.payload.to_bytes(), m.TWIST_STAMPED).twist
                if tw.linear.x == tw.linear.y == tw.angular.z == 0.0:
                    with lock:
                        zeros.append(t)

            sp = Subscriber(session, keys.base_setpoint("robot1"), m.BASE_SETPOINT, on_sp)
            cmd = session.declare_subscriber(ros_cmd_vel(deploy.robot("robot1").base.namespace), on_cmd)
            rt = _spawn([sys.executable, __file__, "--child", "bursts", str(path), str(bursts), "0.4", "0.4"])
            stops = []
            for _ in range(bursts):
                _wait_line(rt, "BURST")
                time.sleep(0.3)
                with lock:
                    t_last = max(rx_setpoints)
                    t_zero = min((z for z in zeros if z > t_last), default=math.inf)
                stops.append((t_zero - t_last) * 1000)
            _wait_line(rt, "FOREVER")
            time.sleep(0.3)
            t_kill = time.monotonic()
            rt.kill()
            rt.wait()
            time.sleep(0.3)
            with lock:
                kill_stop = (min((z for z in zeros if z > t_kill), default=math.inf) - t_kill) * 1000
            sp.close()
            cmd.undeclare()
    finally:
        for p in procs:
            p.terminate()
            p.wait(10)
    return {"after_last_setpoint_ms": stops, "after_kill_ms": kill_stop}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        kind, args = sys.argv[2], sys.argv[3:]
        if kind == "stream":
            child_stream(args[0], args[1], float(args[2]), float(args[3]))
        else:
            child_bursts(args[0], int(args[1]), float(args[2]), float(args[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="per rate and variant")
    ap.add_argument("--bursts", type=int, default=8, help="setpoint bursts for the stop measurement")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = write_free_port_copy(Path(tmp) / "deploy.yaml", fleet=f"bench{os.getpid()}")
        print(f"machine: {os.cpu_count()} CPUs; {args.seconds:g} s per case, 4 streams, one-way latency [ms]")
        print(f"{'rate':>6} {'variant':>8} {'p50':>7} {'p99':>7} {'max':>7} {'lost':>9}   p99 ratio typed/bare")
        ok = True
        for rate in (50.0, 200.0):
            res = {v: measure_latency(path, v, rate, args.seconds) for v in ("bare", "typed")}
            for v, r in res.items():
                ratio = f"   {res['typed']['p99'] / res['bare']['p99']:.2f}" if v == "typed" else ""
                print(f"{rate:6.0f} {v:>8} {r['p50']:7.3f} {r['p99']:7.3f} {r['max']:7.3f} "
                      f"{r['lost']:4d}/{r['sent']:<4d}{ratio}" + (f"   missing: {r['missing']}" if r["lost"] else ""))
            ok &= res["typed"]["p99"] <= 5.0 and res["typed"]["lost"] == 0
        stop = measure_stop(path, args.bursts)
        s = np.asarray(stop["after_last_setpoint_ms"])
        print(f"stop after the last setpoint [ms] over {len(s)} bursts: median {np.median(s):.1f}, max {s.max():.1f}"
              f" (timeout {load_deploy(path).safety.setpoint_timeout * 1000:.0f} ms; goal <= 150)")
        print(f"stop after SIGKILL of the runtime [ms]: {stop['after_kill_ms']:.1f} (goal <= 150)")
        ok &= s.max() <= 150.0 and stop["after_kill_ms"] <= 150.0
        print("goals met" if ok else "GOALS MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
