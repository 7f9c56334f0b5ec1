"""A process that plays the runtime's part on the bus: it holds the runtime's liveliness token and streams
setpoints to one driver at a fixed rate for a while, then keeps the token (or is killed by the test).

Prints ``READY`` once its token is declared and ``LAST <seq> <s>`` after its final setpoint. With ``--sim-time``
it follows the twin's simulated clock in lockstep (its times are then simulated seconds).
"""

from __future__ import annotations

import argparse
import math
import sys

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch, declare_runtime
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.clock import WALL, SimClock


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--deploy", required=True)
    ap.add_argument("--robot", default="robot1")
    ap.add_argument("--kind", choices=["base", "arm"], default="base")
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--duration", type=float, default=1.0, help="[s] of setpoints; negative: until killed")
    ap.add_argument("--hold", type=float, default=2.0, help="[s] to keep the token after the last setpoint")
    ap.add_argument("--target", type=float, nargs="*", default=[],
                    help="base: x y yaw vx vy wz; arm: vx vy vz wx wy wz gripper")
    ap.add_argument("--sim-time", action="store_true", help="follow the twin's simulated clock in lockstep")
    args = ap.parse_args()
    deploy = load_deploy(args.deploy)
    keys = Keys(deploy.fleet)
    session = open_session(deploy, "runtime")
    clock = SimClock() if args.sim_time else WALL
    with clock.attach():
        follower = ClockFollower(session, keys, clock) if args.sim_time else None
        if follower is not None:
            follower.wait_started()
        return stream(args, session, keys, clock)


def stream(args, session, keys, clock) -> int:
    token = declare_runtime(session, keys)
    driver = AliveWatch(session, keys.alive_driver(f"{args.robot}/{args.kind}"))
    if args.kind == "base":
        pub = Publisher(session, keys.base_setpoint(args.robot), m.BASE_SETPOINT, SETPOINT)
        target = (list(args.target) + [0.0] * 6)[:6]
        make = lambda st: m.base_setpoint(st.seq, st.ns, *target)
    else:
        pub = Publisher(session, keys.arm_setpoint(args.robot), m.ARM_SETPOINT, SETPOINT)
        target = (list(args.target) + [0.0] * 6 + [math.nan])[:7]
        make = lambda st: m.arm_setpoint(st.seq, st.ns, m.MODE_TWIST, target[:3], target[3:6], gripper=target[6])
    if not driver.wait(True, 10.0):
        print("driver never appeared", file=sys.stderr)
        return 1
    print("READY", flush=True)
    stamps = Stamper(clock=clock)
    period = 1.0 / args.rate
    t_end = clock.now() + args.duration if args.duration >= 0 else math.inf
    next_t = clock.now()
    st = None
    while clock.now() < t_end:
        st = stamps.next()
        pub.put(make(st))
        t_last = clock.now()
        next_t += period
        clock.sleep(max(0.0, next_t - clock.now()))
    if st is not None:
        print(f"LAST {st.seq} {t_last:.6f}", flush=True)
    clock.sleep(args.hold)
    driver.close()
    pub.close()
    token.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
