"""Picture of ranked grasp pairs: the situation, and the top pairs' footprints and arms, best first."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.ranking.affinity import RankedPairs
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.viz.scene_plot import draw_situation


def ranked_pairs_figure(situation: Situation, candidates: GraspCandidates, ranked: RankedPairs):
    """Left: the map with start and goal. Right: a close-up with each top pair in its own colour (rank 1 boldest)."""
    fig, (ax_map, ax_zoom) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.5, 1]})
    for ax in (ax_map, ax_zoom):
        draw_situation(ax, situation, None, labels=ax is ax_map)
        ax.scatter(candidates.configs[:, 0], candidates.configs[:, 1], s=4, color="grey", zorder=3, linewidths=0)
    cmap = plt.get_cmap("viridis")
    base = situation.robots.base
    n = len(ranked.pairs)
    for rank in reversed(range(n)):
        color = cmap(rank / max(n - 1, 1) * 0.85)
        lw = 2.2 if rank == 0 else 1.0
        for idx in ranked.pairs[rank]:
            row = candidates.configs[idx]
            ax_zoom.add_patch(PolygonPatch(base.footprint_polygon(row[:2]).vertices, closed=True, facecolor="none",
                                           edgecolor=color, lw=lw, zorder=5))
            ax_zoom.plot([row[0], row[2]], [row[1], row[3]], color=color, lw=lw, zorder=6)
        mid = candidates.configs[ranked.pairs[rank], :2].mean(axis=0)
        ax_zoom.annotate(f"{rank + 1}", mid, fontsize=7, color=color, zorder=7)
    cx, cy = situation.T_world_object_start.x, situation.T_world_object_start.y
    half = float(np.max(np.abs(situation.object.polygon))) + situation.robots.arm.sample_radius + 0.6
    ax_zoom.set_xlim(cx - half, cx + half)
    ax_zoom.set_ylim(cy - half, cy + half)
    ax_map.set_title(situation.name, fontsize=9)
    best = ", ".join(f"{i}-{j} ({probability_text(p)})" for (i, j), p in zip(ranked.pairs[:3],
                                                                          ranked.probabilities[:3]))
    ax_zoom.set_title(f"top {n} pairs of m = {candidates.m} (P feasible): {best}", fontsize=8)
    fig.tight_layout()
    return fig


def probability_text(p: float) -> str:
    """``p`` in two decimals, or as ``1-3e-04`` where two decimals would print 1.00 for every top pair."""
    if p < 0.995:
        return f"{p:.2f}"
    return "1" if 1.0 - p < 1e-12 else f"1-{1.0 - p:.0e}"
