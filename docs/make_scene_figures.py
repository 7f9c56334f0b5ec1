"""Regenerate the pictures in docs/scenes.md and docs/procedural.md: `make figures` (or python
docs/make_scene_figures.py)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.resolve import project_configs_dir
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.scene.datasets import load_dataset
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.viz.scene_plot import draw_object, save_figure, scene_overview_figure, situation_figure

IMG = Path(__file__).resolve().parent / "img"
CONFIGS = project_configs_dir()

SCENES = {
    "training_a": ["bar", "rectangle"],
    "training_b": ["bar", "rectangle"],
    "training_c": ["bar", "rectangle"],
    "generalisation": ["t_panel", "triangle", "asymmetric_panel"],
    "lab": ["lab_bar", "lab_l_panel"],
}
OBJECTS = ["bar", "rectangle", "t_panel", "triangle", "asymmetric_panel", "lab_bar", "lab_l_panel"]


def object_gallery() -> None:
    fig, axes = plt.subplots(1, len(OBJECTS), figsize=(2.6 * len(OBJECTS), 2.9))
    for ax, name in zip(axes, OBJECTS):
        obj = load_object(CONFIGS / "objects" / f"{name}.yaml")
        draw_object(ax, obj, Pose2(0.0, 0.0, 0.0), grasp_labels=True)
        ax.plot(0, 0, "+", color="black")
        ax.set_xlim(-0.9, 0.9)
        ax.set_ylim(-0.9, 0.9)
        ax.set_aspect("equal")
        ax.set_title(f"{name}\n{len(obj.grasp_points)} grasp points, {len(obj.convex_pieces)} convex piece(s)",
                     fontsize=8)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    print(save_figure(fig, IMG / "objects.png"))


def m_histograms() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    for ax, name in zip(axes, ["training", "generalisation"]):
        ms = defaultdict(list)
        for s in load_dataset(CONFIGS / "datasets" / f"{name}.yaml").situations():
            ms[s.object.name].append(sample_grasp_candidates(s).m)
        bins = np.linspace(0, max(max(v) for v in ms.values()) + 10, 30)
        for obj, v in ms.items():
            ax.hist(v, bins=bins, alpha=0.55, label=f"{obj} ({min(v)}-{max(v)})")
        ax.set_xlabel("m (grasp candidates per situation)")
        ax.set_ylabel("situations")
        ax.set_title(f"{name}: {sum(len(v) for v in ms.values())} situations", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    print(save_figure(fig, IMG / "m_histograms.png"))


def procedural_gallery() -> None:
    """docs/procedural.md's contact sheet, made by the command that page gives."""
    from cograsp.runtime.cli.main import main as cograsp

    cograsp(["scene", "show", str(CONFIGS / "datasets" / "procedural.yaml"), "--sample", "12", "--columns", "4",
             "--panel-size", "2.6", "--dpi", "90", "--out", str(IMG / "procedural_gallery.png")])


def main() -> None:
    for scene_name, objects in SCENES.items():
        scene = load_scene(CONFIGS / "scenes" / f"{scene_name}.yaml")
        objs = [load_object(CONFIGS / "objects" / f"{o}.yaml") for o in objects]
        print(save_figure(scene_overview_figure(scene, objs), IMG / f"scene_{scene_name}.png"))
    object_gallery()
    situation = load_task(CONFIGS / "tasks" / "default.yaml").situation
    print(save_figure(situation_figure(situation, sample_grasp_candidates(situation)), IMG / "task_default.png"))
    m_histograms()
    procedural_gallery()


if __name__ == "__main__":
    main()
