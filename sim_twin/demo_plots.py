"""Pictures of a demo run from the twin's true poses: the executed paths (PNG) and the run from above (GIF)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.viz.scene_plot import draw_object, draw_scene

ROBOT_COLORS = ("#e4572e", "#17bebb")


def _tracks(poses: dict[str, list], deploy: DeployConfig) -> tuple[list[np.ndarray], np.ndarray]:
    bases = [np.array(poses.get(r.base.mocap_body) or np.zeros((0, 4))) for r in deploy.robots]
    obj = np.array(poses.get("object") or np.zeros((0, 4)))
    return bases, obj


def _footprint(situation, xy) -> np.ndarray:
    return situation.robots.base.footprint_polygon(tuple(xy)).vertices


def _state_at(states: list[tuple[float, dict]], t: float) -> str:
    name = ""
    for ts, s in states:
        if ts <= t:
            name = s.get("state", name)
    return name


def paths_figure(situation, poses: dict[str, list], deploy: DeployConfig, states: list[tuple[float, dict]]):
    """The map with both bases' and the object's executed paths, the object at its start and end."""
    bases, obj = _tracks(poses, deploy)
    fig, ax = plt.subplots(figsize=(8, 6))
    draw_scene(ax, situation.scene)
    draw_object(ax, situation.object, situation.T_world_object_start, style="dashed")
    for k, (r, tr) in enumerate(zip(deploy.robots, bases)):
        if len(tr):
            ax.plot(tr[:, 1], tr[:, 2], "-", color=ROBOT_COLORS[k], lw=1.5, label=f"{r.name} base", zorder=4)
            ax.add_patch(PolygonPatch(_footprint(situation, tr[-1, 1:3]), closed=True, fill=False,
                                      edgecolor=ROBOT_COLORS[k], lw=1.0, zorder=4))
    if len(obj):
        ax.plot(obj[:, 1], obj[:, 2], "-", color="#2a6fdb", lw=1.5, label="object", zorder=4)
        draw_object(ax, situation.object, Pose2(*obj[-1, 1:4]))
    ax.plot(*situation.p_world_goal, "*", ms=14, color="#d62728", zorder=6, label="goal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{situation.name}: executed paths (twin truth)", fontsize=9)
    fig.tight_layout()
    return fig


def save_gif(situation, poses: dict[str, list], deploy: DeployConfig, states: list[tuple[float, dict]],
             path: str | Path, fps: float = 4.0, speed: float = 4.0) -> Path:
    """The run from above: a frame every ``speed / fps`` seconds of mission time, shown at ``fps``."""
    from PIL import Image

    bases, obj = _tracks(poses, deploy)
    if not len(obj):
        raise ValueError("no object poses were recorded: nothing to draw")
    t0, t1 = obj[0, 0], obj[-1, 0]
    frames = []
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=70)
    for t in np.arange(t0, t1 + 1e-9, speed / fps):
        ax.clear()
        draw_scene(ax, situation.scene, labels=False)
        k = min(int(np.searchsorted(obj[:, 0], t)), len(obj) - 1)
        ax.plot(obj[: k + 1, 1], obj[: k + 1, 2], "-", color="#2a6fdb", lw=1.0)
        draw_object(ax, situation.object, Pose2(*obj[k, 1:4]))
        for j, tr in enumerate(bases):
            if len(tr):
                i = min(int(np.searchsorted(tr[:, 0], t)), len(tr) - 1)
                ax.plot(tr[: i + 1, 1], tr[: i + 1, 2], "-", color=ROBOT_COLORS[j], lw=1.0)
                ax.add_patch(PolygonPatch(_footprint(situation, tr[i, 1:3]), closed=True, facecolor=ROBOT_COLORS[j],
                                          alpha=0.5, edgecolor="black", lw=0.6, zorder=5))
        ax.plot(*situation.p_world_goal, "*", ms=12, color="#d62728", zorder=6)
        ax.set_title(f"t = {t - t0:5.1f} s   {_state_at(states, t)}", fontsize=9)
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        frames.append(Image.open(io.BytesIO(buf.getvalue())).convert("P", palette=Image.ADAPTIVE))
    plt.close(fig)
    out = io.BytesIO()
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return atomic_write_bytes(path, out.getvalue())
