"""``cograsp run --deploy configs/deploy/lab.yaml TASK.yaml``: the mission on the robots (or on the twin)."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the mission: rank, verify, approach, grasp, transport, place (robots or twin)",
        description="Waits for the motion capture and both robots' drivers, builds the situation from the live"
        " poses (the task gives the scene, the object and the goal), ranks the grasp pairs with the ONNX model,"
        " verifies them with the planner in rank order, then drives both robots through the mission over the bus."
        " The supervisor stops both robots on stale mocap, a tracking error, a lost driver, an e-stop or an"
        " exception; then the mission waits for 'cograsp mission resume' or 'cograsp mission abort'"
        " (--on-stop abort ends it at once).")
    p.add_argument("task", help="TASK.yaml (scene, object, goal)")
    p.add_argument("--deploy", default="loopback", metavar="FILE",
                   help="deployment config (configs/deploy/NAME.yaml or a bare NAME; default loopback)")
    p.add_argument("--mission", default="default", metavar="FILE",
                   help="mission config (configs/mission/NAME.yaml or a bare NAME; default default)")
    p.add_argument("--model", default=None, help="ONNX model (default: the mission config's)")
    p.add_argument("-k", "--top", type=int, default=None,
                   help="ranked pairs the planner searches past its prefilters (default: the config's top_k)")
    p.add_argument("--on-stop", choices=("wait", "abort", "resume-stale"), default="wait",  # executive.ON_STOP
                   help="after a supervisor stop: wait for a command (default), abort, or resume-stale: resume by"
                        " itself after a stale-mocap stop once the poses are fresh (the twin demo), abort on others")
    p.add_argument("--object-body", default="object", help="mocap body of the object (default object)")
    p.add_argument("--report", default=None, metavar="FILE.json", help="write the mission report here")
    p.add_argument("--sim-time", action="store_true",
                   help="run on the twin's simulated clock, in lockstep with it (cograsp twin serve --sim-time): "
                        "tests and drills; never on the robots")
    p.set_defaults(func=run)

    m = sub.add_parser("mission", help="send a command to a running mission (resume after a stop, abort)")
    m.add_argument("what", choices=("resume", "abort"))
    m.add_argument("--deploy", default="loopback", metavar="FILE")
    m.set_defaults(func=command)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import signal
    from pathlib import Path

    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.clock import WALL, SimClock
    from cograsp.runtime.config.reader import atomic_write_bytes
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.mission.errors import MissionError
    from cograsp.runtime.mission.executive import MissionExecutive
    from cograsp.runtime.scene.tasks import load_task

    situation = load_task(args.task).situation
    deploy = load_deploy(args.deploy)
    cfg = load_mission(args.mission)
    if args.model:
        if not Path(args.model).is_file():
            raise MissionError(f"--model: {args.model} is not a file")
        cfg = dataclasses.replace(cfg, model=Path(args.model).resolve())
    if args.top is not None:
        if args.top < 1:
            raise MissionError(f"-k must be at least 1, got {args.top}")
        cfg = dataclasses.replace(cfg, top_k=args.top, max_screened=max(cfg.max_screened, args.top))
    if args.sim_time and deploy.type != "loopback":
        raise MissionError(f"--sim-time: {deploy.source} is a {deploy.type} deploy config; the simulated clock is "
                           "the twin's, on a loopback config only")
    clock = SimClock() if args.sim_time else WALL
    with clock.attach():  # on the simulated clock, time passes only while this thread waits on it
        ex = MissionExecutive(situation, deploy, cfg, on_stop=args.on_stop, object_body=args.object_body,
                              clock=clock)

        def abort(*_):
            ex.command("abort")
            if ex.streamer is not None:
                ex.streamer.stop("interrupted (SIGINT/SIGTERM)")

        signal.signal(signal.SIGTERM, abort)
        signal.signal(signal.SIGINT, abort)
        try:
            report = ex.run()
        finally:
            ex.close()
    print(describe(report), flush=True)
    if args.report:
        atomic_write_bytes(args.report, json.dumps(report.to_json(), indent=1, default=_plain).encode())
        print(f"wrote {args.report}")
    return 0 if report.outcome == "done" else 1


def _plain(value):
    import numpy as np

    return np.asarray(value).tolist()


def describe(report) -> str:
    """A few lines on a MissionReport."""
    return describe_json(json.loads(json.dumps(report.to_json(), default=_plain)))


def describe_json(report: dict) -> str:
    """A few lines on a mission report as written to JSON."""
    if not report:
        return "mission: no report"
    d = report["decision"]
    lines = [f"mission {report['outcome']}{': ' + report['reason'] if report['reason'] else ''}"]
    if "m" in d:
        untimed = f" ({d['untimed']} feasible but not timed inside their corridor)" if d.get("untimed") else ""
        lines.append(f"  m = {d['m']} candidates; {len(d.get('ranked', []))} ranked; {d.get('planner_calls', 0)} "
                     f"planner calls{untimed}")
    if "chosen_rank" in d:
        lines.append(f"  chosen pair {tuple(d['chosen_pair'])} (rank {d['chosen_rank']}), robots "
                     f"{', '.join(d['robots'])}; decision {d['decision_latency_s']:.2f} s (ranking "
                     f"{1e3 * d['ranking_s']:.0f} ms, planning {d['planning_s']:.2f} s, timing "
                     f"{1e3 * d['timing_s']:.0f} ms)")
    for t in report["transitions"]:
        lines.append(f"  {t['state']:<16} {t['duration']:7.2f} s  {t['outcome']}")
    for s in report["stops"]:
        lines.append(f"  STOP in {s['program']} at {s['tau']:.2f} s: {s['reason']}")
    if report["goal"]:
        g = report["goal"]
        lines.append(f"  object {g['distance']:.3f} m from the goal ({g['goal_room'] or 'pose'}): "
                     f"{'reached' if g['reached'] else 'NOT reached'}")
    return "\n".join(lines)


def command(args: argparse.Namespace) -> int:
    import time

    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.bus.keys import Keys
    from cograsp.runtime.bus.liveliness import declare_owner
    from cograsp.runtime.bus.pubsub import ESTOP, Publisher
    from cograsp.runtime.bus.session import open_session

    deploy = load_deploy(args.deploy)
    with open_session(deploy) as s:
        keys = Keys(deploy.fleet)
        owner = declare_owner(s, keys, "command")  # the runtime takes commands from their owners only
        pub = Publisher(s, keys.mission_command, m.STRING, ESTOP)
        time.sleep(0.3)  # links to the peers, the owner token with them
        pub.put(m.string_msg(args.what))
        time.sleep(0.1)
        pub.close()
        owner.undeclare()
    print(f"sent {args.what}")
    return 0
