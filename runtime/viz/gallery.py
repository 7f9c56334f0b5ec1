"""A contact sheet: many situations in one picture (map, object at its start, grasp candidates, goal), so that a
person can judge a dataset, a procedural family above all, at a glance."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.scene.situation import GOAL_YAW_SAMPLES, Situation
from cograsp.runtime.viz.scene_plot import OBJECT_COLOR, draw_object, draw_scene

GOAL_COLOR = "#2ca02c"


class Panel(NamedTuple):
    """One situation of a contact sheet: the situation, its candidates (or None) and a title (lines)."""

    situation: Situation
    candidates: GraspCandidates | None
    title: str


def goal_pose(situation: Situation) -> Pose2:
    """The goal pose drawn: the goal yaw, or when it is free the first of ``GOAL_YAW_SAMPLES`` yaws that fits."""
    gx, gy = situation.p_world_goal
    if situation.goal_yaw is not None:
        return Pose2(gx, gy, situation.goal_yaw)
    geom = situation.geometry
    for yaw in np.linspace(-math.pi, math.pi, GOAL_YAW_SAMPLES, endpoint=False):
        pose = Pose2(gx, gy, float(yaw))
        if not geom.object_collisions(situation.object, pose):
            return pose
    return Pose2(gx, gy, 0.0)


def draw_panel(ax, panel: Panel) -> None:
    """One situation, without labels: the map, the object at its start with its grasp points, the candidates'
    base positions coloured by grasp point, the object dashed at its goal."""
    s = panel.situation
    draw_scene(ax, s.scene, labels=False)
    outline = s.T_world_object_start.apply(s.object.polygon)
    ax.add_patch(PolygonPatch(outline, closed=True, facecolor=OBJECT_COLOR, alpha=0.6, edgecolor=OBJECT_COLOR,
                              lw=0.8, zorder=3))
    p = s.p_world_grasp_points
    ax.plot(p[:, 0], p[:, 1], "o", ms=1.4, color="white", mec="black", mew=0.3, zorder=6)
    draw_object(ax, s.object, goal_pose(s), style="dashed", color=GOAL_COLOR)
    ax.plot(*s.p_world_goal, marker="o", ms=4, mfc="none", mec=GOAL_COLOR, mew=1.2, zorder=4)
    if panel.candidates is not None and panel.candidates.m:
        cmap = plt.get_cmap("tab20")
        c = panel.candidates
        ax.scatter(c.configs[:, 0], c.configs[:, 1], c=[cmap(int(g) % 20) for g in c.grasp_index], s=1.2,
                   linewidths=0, zorder=4)
    ax.set_title(panel.title, fontsize=6, pad=2)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("")
    ax.set_ylabel("")
    for spine in ax.spines.values():
        spine.set_visible(False)


def contact_sheet(panels: Sequence[Panel], *, columns: int = 4, panel_size: float = 3.0, title: str = ""):
    """A grid of ``panels``, ``columns`` wide, each ``panel_size`` inches wide (and 0.75 of it high)."""
    n = max(len(panels), 1)
    columns = max(1, min(columns, n))
    rows = math.ceil(n / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * panel_size, rows * panel_size * 0.75 + 0.4),
                             squeeze=False)
    for ax, panel in zip(axes.ravel(), panels):
        draw_panel(ax, panel)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=8)
    fig.tight_layout(pad=0.4, h_pad=0.6, w_pad=0.3)
    return fig
