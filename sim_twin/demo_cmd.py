"""``cograsp demo``: the whole mission in the twin, for a newcomer (twin and runtime as separate processes)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="run the whole mission in the twin: twin and runtime as processes on loopback, with a report",
        description="Starts the PyBullet twin (standing in for both robots' drivers and the motion capture) and the"
        " onboard runtime as separate processes talking Zenoh on 127.0.0.1, runs the mission of the task with the"
        " shipped model (rank, verify, approach, grasp, lift, transport, place, release, retreat) and writes a"
        " report: report.json (phase timings, chosen pair and rank, tracking errors, the twin's contacts and goal"
        " check), paths.png and run.gif.")
    p.add_argument("task", nargs="?", default="configs/tasks/default.yaml", help="TASK.yaml (default: the default)")
    p.add_argument("--out", default="out/demo", help="report folder (default out/demo)")
    p.add_argument("--deploy", default="loopback", metavar="FILE", help="deploy config (default loopback)")
    p.add_argument("--mission", default="default", metavar="FILE", help="mission config (default default)")
    p.add_argument("--model", default=None, help="ONNX model (default: the mission config's)")
    p.add_argument("--bases", type=float, nargs=4, metavar=("X1", "Y1", "X2", "Y2"),
                   help="start positions of the robots [m] (default: free places near the start table)")
    p.add_argument("--timeout", type=float, default=600.0,
                   help="give up after this many seconds, start places and the twin's start included (default 600);"
                        " the report is written either way")
    p.add_argument("--no-gif", action="store_true", help="skip the GIF")
    p.add_argument("--sim-time", action="store_true",
                   help="twin and runtime on the twin's simulated clock in lockstep (as the tests run it), instead "
                        "of in real time")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cograsp.sim_twin.demo import run_demo

    print(f"demo: {args.task} in the twin; report in {args.out} (takes a few minutes; at most {args.timeout:g} s)",
          flush=True)
    r = run_demo(args.task, args.out, deploy=args.deploy, mission=args.mission, model=args.model,
                 bases=tuple(args.bases) if args.bases else None, timeout=args.timeout, gif=not args.no_gif,
                 sim_time=args.sim_time)
    from cograsp.runtime.cli.run_cmd import describe_json

    print(describe_json(r.mission))
    print(f"twin: object ends {r.goal_distance:.3f} m from the goal; {len(r.contacts)} contacts reported")
    for c in r.contacts[:10]:
        print(f"  contact: {c}")
    for name, path in r.files.items():
        print(f"  {name}: {path}")
    if r.outcome != "done":
        print(f"demo ended early: {r.outcome} in stage {r.stage}: {r.reason}")
    print("demo " + ("OK" if r.ok else "FAILED"))
    return 0 if r.ok else (2 if r.outcome == "timeout" else 1)
