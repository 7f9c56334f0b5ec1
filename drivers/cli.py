"""``cograsp driver dingo|kinova|mocap --deploy FILE``: run one driver until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("driver", help="run a hardware driver (Dingo-O base, Gen3-lite arm, motion capture)",
                       description="Connect one device to the bus; it stops its hardware when setpoints are older "
                       "than the deploy config's setpoint_timeout or the runtime disappears.")
    p.add_argument("device", choices=["dingo", "kinova", "mocap"], help="which adapter")
    p.add_argument("--deploy", required=True, metavar="FILE",
                   help="deployment config (configs/deploy/NAME.yaml, or a bare NAME)")
    p.add_argument("--robot", help="robot name from the deploy config (dingo, kinova; default: the first)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import signal

    from cograsp.runtime.bus.deploy import load_deploy

    deploy = load_deploy(args.deploy)
    robot = args.robot or deploy.robots[0].name
    if args.device == "dingo":
        from cograsp.drivers.dingo import DingoDriver

        driver = DingoDriver(deploy, robot)
    elif args.device == "kinova":
        from cograsp.drivers.kinova import KinovaDriver

        driver = KinovaDriver(deploy, robot)
    else:
        from cograsp.drivers.mocap import MocapDriver

        driver = MocapDriver(deploy)
    signal.signal(signal.SIGTERM, driver.request_exit)
    signal.signal(signal.SIGINT, driver.request_exit)
    with driver:
        print(f"driver {driver.name} up on fleet {deploy.fleet} ({deploy.type}); Ctrl-C stops it", flush=True)
        driver.run_forever()
    print(f"driver {driver.name} down: {driver.stops} stops, {driver.rejected} payloads rejected", flush=True)
    return 0
