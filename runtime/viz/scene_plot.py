"""Top-down pictures of scenes and situations (matplotlib, no display needed)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.world import scene_geometry

WALL_COLOR = "#4d4d4d"
TABLE_COLOR = "#c8a46e"
OBJECT_COLOR = "#2a6fdb"


def draw_scene(ax, scene: SceneConfig, *, labels: bool = True) -> None:
    """Occupancy raster, obstacles, rooms and map bounds of ``scene`` on ``ax``."""
    raster = scene_geometry(scene).raster
    ax.imshow(raster.occupied, origin="lower", extent=raster.extent, cmap="Greys", vmin=0, vmax=3,
              interpolation="nearest", zorder=0)
    for o in scene.obstacles:
        color = WALL_COLOR if o.kind == "wall" else TABLE_COLOR
        ax.add_patch(PolygonPatch(o.polygon.vertices, closed=True, facecolor=color, edgecolor="black", lw=0.6,
                                  alpha=0.9, zorder=1))
        if labels and o.kind == "table":
            ax.text(*o.center, o.name.replace("table_", "T"), ha="center", va="center", fontsize=7, zorder=5,
                    clip_on=True)  # a label outside a close-up would squeeze the figure's layout
    for r in scene.rooms:
        ax.plot(*r.center, marker="x" if r.occupied else "*", ms=9, color="grey" if r.occupied else "#d62728",
                zorder=4)
        if labels:
            ax.annotate(r.name + (" (occupied)" if r.occupied else ""), r.center, xytext=(4, 4),
                        textcoords="offset points", fontsize=7, zorder=5)
    (x0, y0), (x1, y1) = scene.bounds
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="black", lw=1.0)
    ax.set_xlim(x0 - 0.1, x1 + 0.1)
    ax.set_ylim(y0 - 0.1, y1 + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_object(ax, obj: ObjectConfig, T_world_object: Pose2, *, style: str = "solid", grasp_labels: bool = False,
                color: str = OBJECT_COLOR) -> None:
    outline = T_world_object.apply(obj.polygon)
    dashed = style == "dashed"
    ax.add_patch(PolygonPatch(outline, closed=True, facecolor="none" if dashed else color, alpha=0.9 if dashed else 0.5,
                              edgecolor=color, lw=1.2, ls="--" if dashed else "-", zorder=3))
    if not dashed:
        p = T_world_object.apply(obj.grasp_points)
        ax.plot(p[:, 0], p[:, 1], "o", ms=3.5, color="white", mec="black", mew=0.7, zorder=6)
        if grasp_labels:
            for i, q in enumerate(p):
                ax.annotate(str(i), q, xytext=(2, 2), textcoords="offset points", fontsize=6, zorder=7)


def draw_candidates(ax, situation: Situation, candidates: GraspCandidates) -> None:
    """Base positions coloured by grasp point, a line to their grasp point, one footprint per grasp point."""
    cmap = plt.get_cmap("tab20")
    base = situation.robots.base
    shown: set[int] = set()
    for row, g in zip(candidates.configs, candidates.grasp_index):
        color = cmap(int(g) % 20)
        ax.plot([row[0], row[2]], [row[1], row[3]], color=color, lw=0.3, alpha=0.5, zorder=2)
        if int(g) not in shown:  # one footprint per grasp point keeps the picture readable
            shown.add(int(g))
            fp = base.footprint_polygon(row[:2]).vertices
            ax.add_patch(PolygonPatch(fp, closed=True, facecolor="none", edgecolor=color, lw=0.8, zorder=2))
    ax.scatter(candidates.configs[:, 0], candidates.configs[:, 1], c=[cmap(int(g) % 20) for g in
               candidates.grasp_index], s=6, zorder=4, linewidths=0)


def draw_situation(ax, situation: Situation, candidates: GraspCandidates | None, *, labels: bool = True) -> None:
    draw_scene(ax, situation.scene, labels=labels)
    draw_object(ax, situation.object, situation.T_world_object_start, grasp_labels=labels)
    gx, gy = situation.p_world_goal
    if situation.goal_yaw is not None:
        draw_object(ax, situation.object, Pose2(gx, gy, situation.goal_yaw), style="dashed")
    ax.plot(gx, gy, marker="o", ms=10, mfc="none", mec="#2ca02c", mew=2, zorder=4)
    if candidates is not None:
        draw_candidates(ax, situation, candidates)


def situation_figure(situation: Situation, candidates: GraspCandidates | None = None):
    """Two panels: the whole map with start and goal, and a close-up of the start with the candidates."""
    fig, (ax_map, ax_zoom) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.5, 1]})
    draw_situation(ax_map, situation, candidates)
    goal = f"goal {situation.goal_room or 'pose'} ({situation.p_world_goal[0]:.2f}, {situation.p_world_goal[1]:.2f}),"
    goal += " any yaw" if situation.goal_yaw is None else f" yaw {situation.goal_yaw:.2f}"
    ax_map.set_title(f"{situation.name}\n{goal}", fontsize=9)
    draw_situation(ax_zoom, situation, candidates, labels=True)
    cx, cy = situation.T_world_object_start.x, situation.T_world_object_start.y
    half = float(np.max(np.abs(situation.object.polygon))) + situation.robots.arm.sample_radius + 0.6
    ax_zoom.set_xlim(cx - half, cx + half)
    ax_zoom.set_ylim(cy - half, cy + half)
    m = "no candidates drawn" if candidates is None else (
        f"m = {candidates.m} candidates ({len(situation.object.grasp_points)} grasp points x "
        f"{situation.robots.arm.samples} samples)")
    ax_zoom.set_title(m, fontsize=9)
    fig.tight_layout()
    return fig


def scene_overview_figure(scene: SceneConfig, objects: Sequence[ObjectConfig] = ()):
    """A scene with ``objects`` placed on its tables (cycling, yaw 0), e.g. for docs/scenes.md."""
    fig, ax = plt.subplots(figsize=(9, 9 * (scene.upper[1] - scene.lower[1]) / (scene.upper[0] - scene.lower[0])
                                    + 0.6))
    draw_scene(ax, scene)
    if objects:
        for k, table in enumerate(scene.tables):
            draw_object(ax, objects[k % len(objects)], Pose2(table.center[0], table.center[1], 0.0))
    names = ", ".join(o.name for o in objects)
    ax.set_title(f"scene {scene.name}" + (f" with {names}" if names else ""), fontsize=10)
    fig.tight_layout()
    return fig


def save_figure(fig, path: str | Path, dpi: int = 130) -> Path:
    """Save atomically (a half-written image never replaces a good one) and close the figure."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
