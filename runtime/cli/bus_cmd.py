"""``cograsp bus status|estop|router``: look at the bus, latch or release the e-stop, run the lab router."""

from __future__ import annotations

import argparse
import math
import time


def register(sub: argparse._SubParsersAction) -> None:
    bus = sub.add_parser("bus", help="who is on the bus and what the drivers do; e-stop")
    bus_sub = bus.add_subparsers(dest="bus_command", metavar="SUBCOMMAND")
    bus_sub.required = True
    st = bus_sub.add_parser("status", help="live components, driver states and mocap validity",
                            description="Lists the liveliness tokens of the fleet, then listens for --seconds and "
                            "prints each driver's last status and each mocap body's share of valid samples.")
    st.add_argument("--deploy", required=True, metavar="FILE", help="deployment config (or a bare NAME)")
    st.add_argument("--seconds", type=float, default=1.0, help="how long to listen [s]")
    st.set_defaults(func=run_status)
    es = bus_sub.add_parser("estop", help="latch the e-stop of every base (or release it with --release)",
                            description="Publishes std_msgs/Bool on cograsp/<fleet>/estop and waits until each "
                            "live base driver reports it.")
    es.add_argument("--deploy", required=True, metavar="FILE", help="deployment config (or a bare NAME)")
    es.add_argument("--release", action="store_true", help="release a latched e-stop")
    es.add_argument("--timeout", type=float, default=2.0, help="how long to wait for the drivers [s]")
    es.set_defaults(func=run_estop)
    ro = bus_sub.add_parser("router", help="run the lab router (mutual TLS, access control) from a lab config",
                            description="Runs a Zenoh router listening on the config's zenoh.routers endpoints over "
                            "mutual TLS with certificates/router.pem, enforcing the access control built from the "
                            "config (docs/deploy.md, \"Lab certificates and access control\"), until interrupted.")
    ro.add_argument("--deploy", required=True, metavar="FILE", help="lab deployment config (or a bare NAME)")
    ro.add_argument("--print-config", action="store_true",
                    help="print the router's Zenoh config (JSON, for zenohd -c) instead of running it")
    ro.set_defaults(func=run_router)


def _alive(session, keys, timeout: float = 0.5) -> list[str]:
    names = set()
    for reply in session.liveliness().get(keys.alive_all, timeout=timeout):
        if reply.ok is not None:
            names.add(str(reply.ok.key_expr).removeprefix(keys.prefix + "/alive/"))
    return sorted(names)


def run_status(args: argparse.Namespace) -> int:
    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.keys import Keys
    from cograsp.runtime.bus.pubsub import Subscriber
    from cograsp.runtime.bus.session import open_session

    deploy = load_deploy(args.deploy)
    keys = Keys(deploy.fleet)
    status: dict[str, object] = {}
    bodies: dict[str, list[int]] = {}

    def on_body(msg, key, _t):
        c = bodies.setdefault(key.rsplit("/", 1)[1], [0, 0])
        c[0] += 1
        c[1] += bool(msg.valid)

    with open_session(deploy) as session:
        time.sleep(0.2)  # links to the peers
        subs = [Subscriber(session, keys.prefix + "/*/*/status", m.DRIVER_STATUS,
                           lambda msg, k, t: status.__setitem__(msg.driver, msg)),
                Subscriber(session, keys.mocap_status, m.DRIVER_STATUS,
                           lambda msg, k, t: status.__setitem__(msg.driver, msg)),
                Subscriber(session, keys.mocap_bodies, m.MOCAP_BODY, on_body)]
        alive = _alive(session, keys)
        time.sleep(args.seconds)
        for s in subs:
            s.close()
    print(f"fleet {deploy.fleet} ({deploy.type}): alive: {', '.join(alive) or 'nobody'}")
    for name in sorted(status):
        s = status[name]
        age = f"{s.setpoint_age * 1000:.0f} ms" if not math.isnan(s.setpoint_age) else "-"
        sent = ", ".join(f"{v:+.3f}" for v in s.sent)
        state = m.enum_name(m.DriverState, s.state)
        if name == "mocap":
            print(f"  {name:12s} {state:8s} {s.detail}")
            continue
        kinds = ", ".join(f"{k.name.lower()} {n}" for k, n in m.status_rejects(s).items())
        stop = f"  stop: {m.enum_name(m.StopReason, s.stop_reason)}" if s.stop_reason else ""
        grasp = f"  grasp: {m.enum_name(m.GraspState, s.grasp)}" if s.grasp else ""
        print(f"  {name:12s} {state:8s} setpoint {s.setpoint_seq} ({age})  rejected {s.rejected}"
              f"{f' ({kinds})' if kinds else ''}{stop}{grasp}  sent [{sent}]{' clamped' if s.clamped else ''}"
              f"  {s.detail}")
    for body in sorted(bodies):
        n, valid = bodies[body]
        print(f"  mocap {body:10s} {n / args.seconds:6.1f} samples/s, {100.0 * valid / n:5.1f} % valid")
    return 0


def run_estop(args: argparse.Namespace) -> int:
    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.keys import Keys
    from cograsp.runtime.bus.liveliness import declare_owner
    from cograsp.runtime.bus.pubsub import ESTOP, Publisher, Subscriber
    from cograsp.runtime.bus.session import open_session
    from cograsp.runtime.errors import CograspError

    deploy = load_deploy(args.deploy)
    keys = Keys(deploy.fleet)
    engaged = not args.release
    states: dict[str, int] = {}
    with open_session(deploy) as session:
        owner = declare_owner(session, keys, "estop")  # the bases take the e-stop from its owners only
        time.sleep(0.2)
        bases = [a for a in _alive(session, keys) if a.endswith("/base")]
        sub = Subscriber(session, keys.prefix + "/*/base/status", m.DRIVER_STATUS,
                         lambda msg, k, t: states.__setitem__(msg.driver, msg.state))
        pub = Publisher(session, keys.estop, m.BOOL, ESTOP)
        t_end = time.monotonic() + args.timeout
        done = lambda: all((states.get(b) == m.STATE_ESTOP) == engaged and b in states for b in bases)
        while time.monotonic() < t_end and not done():
            pub.put(m.bool_msg(engaged))
            time.sleep(0.05)
        sub.close()
        pub.close()
        owner.undeclare()
    what = "latched" if engaged else "released"
    if not bases:
        raise CograspError(f"e-stop {what} on {keys.estop}, but no base driver is alive to take it")
    if not done():
        missing = [b for b in bases if (states.get(b) == m.STATE_ESTOP) != engaged]
        raise CograspError(f"e-stop sent, but {', '.join(missing)} did not confirm within {args.timeout:g} s")
    print(f"e-stop {what}: {', '.join(bases)}")
    return 0


def run_router(args: argparse.Namespace) -> int:
    import json
    import signal
    import threading

    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.session import open_router, router_config

    deploy = load_deploy(args.deploy)
    if args.print_config:
        print(json.dumps(json.loads(str(router_config(deploy))), indent=2))
        return 0
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_router(deploy):
        print(f"lab router of fleet {deploy.fleet} on {', '.join(deploy.zenoh.routers)} (mutual TLS, access "
              "control)", flush=True)
        while not stop.wait(0.5):
            pass
    return 0
