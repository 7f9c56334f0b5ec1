"""``cograsp scene show``: a picture of a task or a scene."""

from __future__ import annotations

import argparse

from runtime.cli.inputs import load_task_or_scene
from runtime.config.objects import load_object
from runtime.config.reader import Where
from runtime.config.resolve import resolve_name
from runtime.scene.situation import Situation


def register(sub: argparse._SubParsersAction) -> None:
    scene = sub.add_parser("scene", help="look at scenes and tasks")
    scene_sub = scene.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    scene_sub.required = True
    show = scene_sub.add_parser(
        "show",
        help="draw a task (map, obstacles, object, grasp points, candidates) or a scene",
        description="Draw the occupancy map, obstacles and rooms; for a task also the object at its start and goal,"
        " the grasp points and the grasp candidates coloured by grasp point.",
    )
    show.add_argument("path", help="TASK.yaml or SCENE.yaml")
    show.add_argument("--out", required=True, help="output image (.png, .pdf, .svg)")
    show.add_argument("--objects", nargs="*", default=[], metavar="NAME",
                      help="for a scene: objects to draw on its tables (one per table, cycling)")
    show.add_argument("--no-candidates", action="store_true", help="for a task: leave the candidates out")
    show.set_defaults(func=run_show)


def run_show(args: argparse.Namespace) -> int:
    from runtime.grasping.candidates import sample_grasp_candidates
    from runtime.viz.scene_plot import save_figure, scene_overview_figure, situation_figure

    loaded = load_task_or_scene(args.path)
    if isinstance(loaded, Situation):
        cands = None if args.no_candidates else sample_grasp_candidates(loaded)
        fig = situation_figure(loaded, cands)
        summary = f"{loaded.name}: m = {cands.m}" if cands is not None else loaded.name
    else:
        where = Where(args.path, "")
        objects = [load_object(resolve_name("objects", n, where, "--objects")) for n in args.objects]
        fig = scene_overview_figure(loaded, objects)
        summary = f"scene {loaded.name}: {len(loaded.obstacles)} obstacles, {len(loaded.rooms)} rooms"
    path = save_figure(fig, args.out)
    print(f"{summary}\nwrote {path}")
    return 0
