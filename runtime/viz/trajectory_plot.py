"""Top-down pictures of planned transports: the object and both footprints along the path."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.planning.planner import PlanResult
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.viz.scene_plot import draw_object, draw_scene

ROBOT_COLORS = ("#d62728", "#9467bd")


def trajectory_figure(situation: Situation, result: PlanResult, snapshots: int = 12):
    """The map with the object and both base footprints at ``snapshots`` times, and both base paths."""
    fig, ax = plt.subplots(figsize=(10, 10 * (situation.scene.upper[1] - situation.scene.lower[1])
                                    / (situation.scene.upper[0] - situation.scene.lower[0]) + 0.8))
    draw_scene(ax, situation.scene)
    title = f"{situation.name}\npair ({result.i}, {result.j}): "
    if not result.feasible or result.chain is None:
        draw_object(ax, situation.object, situation.T_world_object_start)
        if result.formation is not None:
            starts = result.formation.q0[:4].reshape(2, 2)
        else:
            starts = sample_grasp_candidates(situation).configs[[result.i, result.j], :2]
        for k, base in enumerate(starts):
            fp = situation.robots.base.footprint_polygon(base).vertices
            ax.add_patch(PolygonPatch(fp, closed=True, fill=False, edgecolor=ROBOT_COLORS[k], lw=1.5))
        ax.set_title(title + f"infeasible ({result.reason}): {result.detail}", fontsize=8)
        fig.tight_layout()
        return fig
    t, q, _, _ = result.chain.sample(20)
    for k in range(2):
        ax.plot(q[:, 2 * k], q[:, 2 * k + 1], color=ROBOT_COLORS[k], lw=1.2, label=f"robot {k + 1}")
    ax.plot(q[:, 4], q[:, 5], color="#2a6fdb", lw=1.0, ls="--", label="object")
    times = np.linspace(0.0, result.chain.duration, snapshots)
    qs = result.chain.at(times)
    alphas = np.linspace(0.25, 0.9, snapshots)
    base = situation.robots.base
    for qk, a in zip(qs, alphas):
        outline = Pose2(qk[4], qk[5], qk[6]).apply(situation.object.polygon)
        ax.add_patch(PolygonPatch(outline, closed=True, facecolor="#2a6fdb", alpha=0.35 * a, edgecolor="#2a6fdb",
                                  lw=0.6, zorder=3))
        for k in range(2):
            fp = base.footprint_polygon(qk[2 * k:2 * k + 2]).vertices
            ax.add_patch(PolygonPatch(fp, closed=True, fill=False, edgecolor=ROBOT_COLORS[k], alpha=a, lw=0.8,
                                      zorder=3))
    ax.legend(loc="upper right", fontsize=8)
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in result.timings.items())
    ax.set_title(title + f"feasible, {result.chain.segments} Bezier segments, re-checked at "
                 f"{result.recheck.samples} samples\n{timing}", fontsize=8)
    fig.tight_layout()
    return fig
