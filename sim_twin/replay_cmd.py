"""``cograsp twin replay TASK.yaml --pair I J [--out replay.gif]``: plan a pair, replay it in the twin, report."""

from __future__ import annotations

import argparse


def register(twin_sub: argparse._SubParsersAction) -> None:
    p = twin_sub.add_parser(
        "replay", help="plan a grasp pair and replay it in the twin (paper Fig. 6a)",
        description="Plan candidates I (robot 1) and J (robot 2) of the task, drive both robots and the held object"
        " along the trajectory in PyBullet as the labels replay it (the object carried the mission's lift above its"
        " rest height, the bases at 90 %% of their speed limit) and list every contact that should not happen"
        " (time, kind, bodies)."
        " --out writes a GIF: the map from above beside an angled view following the object (TinyRenderer,"
        " no display needed). Exit status 0 when the replay is clean, 1 when not (or the pair is infeasible).")
    p.add_argument("task", help="TASK.yaml")
    p.add_argument("--pair", nargs=2, type=int, metavar=("I", "J"), required=True)
    p.add_argument("--out", help="animated GIF of the replay")
    p.add_argument("--duration", type=float, default=None, help="replay only the first SECONDS")
    p.add_argument("--fps", type=float, default=10.0, help="GIF frames per trajectory second (default 10)")
    p.add_argument("--size", nargs=2, type=int, default=(360, 270), metavar=("W", "H"), help="pixels of each view")
    p.add_argument("--gui", action="store_true", help="show the PyBullet window (needs a display)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import logging

    from cograsp.runtime.drake_log import quiet_drake
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.sim_twin.render import GifRecorder
    from cograsp.sim_twin.replay import as_replayed, grasp_indices_of, replay

    verbose = logging.getLogger().level <= logging.DEBUG
    quiet_drake(verbose)
    situation = load_task(args.task).situation
    i, j = args.pair
    result = CooperativePlanner(situation).plan_pair(i, j)
    if not result.feasible:
        print(f"{situation.name}: pair ({i}, {j}) infeasible ({result.reason}): nothing to replay. {result.detail}")
        return 1
    grasps = grasp_indices_of(situation, result.formation.p_object_grasp)
    recorder = GifRecorder(*args.size, fps=args.fps) if args.out else None
    carried, chain = as_replayed(situation, result.chain)
    report = replay(carried, chain, grasps, duration=args.duration, gui=args.gui, on_frame=recorder,
                    frame_hz=args.fps)
    verdict = "clean" if report.clean else f"{len(report.events)} contact(s) that should not happen"
    print(f"{situation.name}: pair ({i}, {j}), grasp points {grasps}: replay of {report.duration:.2f} s {verdict}"
          f" ({report.physics_steps} physics steps in {report.wall_time:.2f} s, {report.real_time_factor:.1f}x real"
          f" time; grasps held to {1000 * report.max_grasp_error:.2f} mm)")
    for event in report.events:
        print("  " + event.describe())
    if recorder is not None:
        print(f"wrote {recorder.save(args.out)} ({len(recorder.frames)} frames)")
    return 0 if report.clean else 1
