"""``cograsp twin serve TASK.yaml [--deploy FILE]``: the twin as the hardware stand-in, in real time on the bus."""

from __future__ import annotations

import argparse


def register(twin_sub: argparse._SubParsersAction) -> None:
    p = twin_sub.add_parser(
        "serve", help="run the twin in real time on the bus, in place of the drivers and the motion capture",
        description="Run the task's PyBullet world in real time. It takes the base and arm setpoints the real "
        "drivers take (same limits, same watchdog: stale setpoints or a lost runtime stop the robots), publishes "
        "simulated motion capture for both bases and the object, driver status and the drivers' liveliness tokens,"
        " so that a runtime cannot tell it from the lab. Ctrl-C (or SIGTERM) stops it and prints the loop's "
        "achieved rates.")
    p.add_argument("task", help="TASK.yaml (scene, object, start)")
    p.add_argument("--deploy", default="loopback", metavar="FILE",
                   help="deployment config (configs/deploy/NAME.yaml or a bare NAME; default loopback)")
    p.add_argument("--role", default="twin", help="Zenoh role in the deploy config (default twin)")
    p.add_argument("--mocap-rate", type=float, default=120.0, metavar="HZ", help="mocap frame rate (default 120)")
    p.add_argument("--noise", type=float, default=0.0005, metavar="M",
                   help="mocap position noise, standard deviation per axis [m] (default 0.0005)")
    p.add_argument("--angle-noise", type=float, default=0.002, metavar="RAD",
                   help="mocap orientation noise, standard deviation per axis [rad] (default 0.002)")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P",
                   help="share of mocap samples lost per body, in [0, 1) (default 0)")
    p.add_argument("--dropout-length", type=float, default=3.0, metavar="FRAMES",
                   help="mean length of a dropout [frames] (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the mocap noise (default 0)")
    p.add_argument("--object-body", default="object", help="mocap body name of the object (default object)")
    p.add_argument("--bases", type=float, nargs=4, metavar=("X1", "Y1", "X2", "Y2"),
                   help="start positions of the bases [m] (default: the two grasp candidates farthest apart)")
    p.add_argument("--physics-hz", type=float, default=240.0, help="physics rate (default 240)")
    p.add_argument("--arm-rate", type=float, default=60.0, help="arm control (IK) rate (default 60)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--sim-time", action="store_true",
                   help="run on simulated time, in lockstep with the processes that follow its clock (cograsp run "
                        "--sim-time, tests): it steps only once each has consumed the step before, and not at all "
                        "while none is there (loopback deploy configs only)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import signal

    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.backends.mocap_model import MocapNoise
    from cograsp.sim_twin.backends.server import ServeOptions, TwinServeError, TwinServer

    situation = load_task(args.task).situation
    deploy = load_deploy(args.deploy)
    for name, value in (("--noise", args.noise), ("--angle-noise", args.angle_noise)):
        if value < 0:
            raise TwinServeError(f"{name} must be >= 0, got {value}")
    if not 0.0 <= args.dropout < 1.0:
        raise TwinServeError(f"--dropout must be in [0, 1), got {args.dropout}")
    if args.dropout_length < 1.0:
        raise TwinServeError(f"--dropout-length must be >= 1 frame, got {args.dropout_length}")
    bases = None
    if args.bases:
        x1, y1, x2, y2 = args.bases
        bases = ((x1, y1), (x2, y2))
    options = ServeOptions(
        mocap_rate=args.mocap_rate, noise=MocapNoise(args.noise, args.angle_noise, args.dropout, args.dropout_length),
        seed=args.seed, physics_hz=args.physics_hz, arm_rate=args.arm_rate, object_body=args.object_body,
        bases=bases, role=args.role, sim_time=args.sim_time)
    server = TwinServer(situation, deploy, options)
    signal.signal(signal.SIGTERM, server.request_exit)
    signal.signal(signal.SIGINT, server.request_exit)
    try:
        (x1, y1), (x2, y2) = server.starts
        print(f"twin up on fleet {deploy.fleet} ({deploy.type}): {situation.name}; bases at ({x1:.3f}, {y1:.3f}) "
              f"and ({x2:.3f}, {y2:.3f}); mocap {args.mocap_rate:g} Hz; "
              f"{'simulated time, lockstep with its clock followers' if args.sim_time else 'real time'}; "
              "Ctrl-C stops it", flush=True)
        stats = server.run(args.duration)
        print(f"twin down: {stats.describe()}", flush=True)
        for dev in (*server.bases, *server.arms):
            print(f"  {dev.name}: {dev.watchdog.stops} stops, {dev.rejected} payloads rejected", flush=True)
        contacts = server.contacts()
        print(f"  {len(contacts)} collisions reported on twin/contacts", flush=True)
        for c in contacts:
            print(f"    {c.describe()}", flush=True)
    finally:
        server.close()
    return 0
