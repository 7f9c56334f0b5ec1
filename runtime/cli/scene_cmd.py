"""``cograsp scene show``: a picture of a task, a scene or a dataset (a contact sheet of a seeded sample);
``cograsp scene export``: any situation of a dataset as ordinary scene, object and task YAML."""

from __future__ import annotations

import argparse

from cograsp.runtime.cli.inputs import load_task_or_scene
from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.reader import Where, load_yaml
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.scene.situation import Situation


def register(sub: argparse._SubParsersAction) -> None:
    scene = sub.add_parser("scene", help="look at scenes, tasks and datasets; export a dataset's situation")
    scene_sub = scene.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    scene_sub.required = True
    show = scene_sub.add_parser(
        "show",
        help="draw a task (map, obstacles, object, grasp points, candidates), a scene, or a dataset's contact sheet",
        description="Draw the occupancy map, obstacles and rooms; for a task also the object at its start and goal,"
        " the grasp points and the grasp candidates coloured by grasp point; for a dataset (a procedural family"
        " above all) a contact sheet of a seeded sample of its situations, one panel each.",
    )
    show.add_argument("path", help="TASK.yaml, SCENE.yaml or DATASET.yaml")
    show.add_argument("--out", required=True, help="output image (.png, .pdf, .svg)")
    show.add_argument("--objects", nargs="*", default=[], metavar="NAME",
                      help="for a scene: objects to draw on its tables (one per table, cycling)")
    show.add_argument("--no-candidates", action="store_true", help="for a task or dataset: leave the candidates out")
    show.add_argument("--sample", type=int, default=12, metavar="N",
                      help="for a dataset: situations on the sheet (default 12; a family: one per scene drawn)")
    show.add_argument("--seed", type=int, default=0, help="for a dataset: the sample's seed (default 0)")
    show.add_argument("--columns", type=int, default=4, help="for a dataset: panels per row (default 4)")
    show.add_argument("--panel-size", type=float, default=3.0, metavar="INCHES",
                      help="for a dataset: width of one panel (default 3.0)")
    show.add_argument("--dpi", type=int, default=130, help="dots per inch of a PNG (default 130)")
    show.set_defaults(func=run_show)

    export = scene_sub.add_parser(
        "export",
        help="write a dataset's situation as ordinary YAML (scene, object, robots, task)",
        description="Write situation I of a dataset (a procedural family's or a hand-written one's) under OUT as"
        " tasks/NAME.yaml, scenes/SCENE.yaml, objects/OBJECT.yaml and robots/ROBOTS.yaml, load the task back"
        " and check its content hash. Open, edit and use the task with every other command.",
    )
    export.add_argument("dataset", help="DATASET.yaml")
    export.add_argument("--situation", type=int, nargs="+", required=True, metavar="I",
                        help="situation indices in the dataset's order")
    export.add_argument("--out", required=True, help="output folder")
    export.set_defaults(func=run_export)


def _is_dataset(data: dict) -> bool:
    return "yaws" in data or "family" in data


def run_show(args: argparse.Namespace) -> int:
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.viz.scene_plot import save_figure, scene_overview_figure, situation_figure

    if _is_dataset(load_yaml(args.path)):
        return _show_dataset(args)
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
    path = save_figure(fig, args.out, dpi=args.dpi)
    print(f"{summary}\nwrote {path}")
    return 0


def _show_dataset(args: argparse.Namespace) -> int:
    import numpy as np

    from cograsp.runtime.errors import CograspError
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.procedural.family import ProceduralDataset
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.viz.gallery import Panel, contact_sheet
    from cograsp.runtime.viz.scene_plot import save_figure

    if args.sample < 1 or args.columns < 1 or not 0.5 <= args.panel_size <= 20 or not 10 <= args.dpi <= 600:
        raise CograspError("--sample and --columns must be at least 1, --panel-size 0.5-20 inches, --dpi 10-600")
    dataset = load_dataset(args.path)
    rng = np.random.default_rng(args.seed)
    panels = []
    if isinstance(dataset, ProceduralDataset):
        per_scene = len(dataset) // dataset.n_scenes
        scenes = np.sort(rng.choice(dataset.n_scenes, size=min(args.sample, dataset.n_scenes), replace=False))
        indices = [int(k * per_scene + rng.integers(per_scene)) for k in scenes]
        for i in indices:
            s = dataset.situation(i)
            k, j, _, _ = dataset.index(i)
            drawn, obj = dataset.drawn_scene(k), dataset.drawn_object(k, j)
            widths = ", ".join(f"{b - a:.2f}" for a, b in drawn.layout.passages)
            cands = None if args.no_candidates else sample_grasp_candidates(s)
            m = "" if cands is None else f", m={cands.m}"
            panels.append(Panel(s, cands, f"#{i} {obj.shape} {obj.mass:.2f} kg{m}\npassage {widths} m, "
                                          f"{s.start_table} -> {s.goal_room}"))
    else:
        situations = list(dataset.situations())
        indices = sorted(int(i) for i in rng.choice(len(situations), size=min(args.sample, len(situations)),
                                                     replace=False))
        for i in indices:
            s = situations[i]
            cands = None if args.no_candidates else sample_grasp_candidates(s)
            m = "" if cands is None else f", m={cands.m}"
            panels.append(Panel(s, cands, f"#{i} {s.object.name}{m}\n{s.scene.name}, {s.start_table} -> "
                                          f"{s.goal_room}"))
    title = f"dataset {dataset.name}: {len(panels)} of {len(dataset)} situations (sample seed {args.seed})"
    fig = contact_sheet(panels, columns=args.columns, panel_size=args.panel_size, title=title)
    path = save_figure(fig, args.out, dpi=args.dpi)
    print(f"{title}: situations {', '.join(str(i) for i in indices)}\nwrote {path}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from cograsp.runtime.errors import CograspError
    from cograsp.runtime.procedural.export import export_situation
    from cograsp.runtime.procedural.family import ProceduralDataset
    from cograsp.runtime.scene.datasets import load_dataset

    dataset = load_dataset(args.dataset)
    family = isinstance(dataset, ProceduralDataset)
    bad = [i for i in args.situation if not 0 <= i < len(dataset)]
    if bad:
        raise CograspError(f"--situation {bad[0]}: the dataset {dataset.name} has {len(dataset)} situations "
                           f"(0..{len(dataset) - 1})")
    if family:
        situations = {i: dataset.situation(i) for i in args.situation}
    else:
        every = list(dataset.situations())
        situations = {i: every[i] for i in args.situation}
    for i, s in situations.items():
        header = f"Situation {i} of dataset {dataset.name} ({args.dataset}), written by cograsp scene export."
        note = ""
        if family:
            k, j, _, _ = dataset.index(i)
            obj = dataset.drawn_object(k, j)
            note = f"Drawn shape: {obj.shape}; {obj.mass:.3f} kg as foam board."
            header += f"\nFamily seed {dataset.seed}."
        done = export_situation(s, args.out, f"{dataset.name}_{i:05d}", header, note)
        print(f"situation {i} ({s.name}): content hash {done.content_hash}\n  task {done.task}\n  scene {done.scene}"
              f"\n  object {done.object}" + (f"\n  robots {done.robots}" if done.robots else ""))
    return 0
