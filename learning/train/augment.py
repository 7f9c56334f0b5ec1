"""Training-time augmentation by a symmetry of the labels (config ``train.augment``): the situation mirrored across
a line of constant y.

Why this one: the robots' bases keep world yaw 0, their footprints are symmetric about the base's x axis, the arm
sits on that axis and joint 1's range is symmetric about it (``configs/robots``), and the candidates lie on circles
sampled at angles 2 pi k / n from the world x axis, a set the mirror maps onto itself. So a pair feasible in a
situation is feasible in its mirror image (up to the arm's own asymmetries in the twin replay). Mirroring across a
line of constant x, or turning the scene by pi, would move the grasp bearings to the back of the base, where joint
1 cannot reach: those are not symmetries here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.sample import SituationSample


def mirror_y(s: SituationSample) -> SituationSample:
    """The sample mirrored across the raster's middle line y = y0 + ny res / 2: the occupancy's rows reversed, every
    y of outline, candidates and goal reflected, the outline's vertex order reversed (it keeps its orientation),
    the labels (indexed by candidate row) unchanged. ``meta["mirrored"]`` flips."""
    r = s.raster
    y_mid = float(r.origin[1]) + r.shape[0] * r.resolution / 2.0

    def flip(xy: np.ndarray, cols: tuple[int, ...]) -> np.ndarray:
        out = np.array(xy, dtype=float, copy=True)
        for c in cols:
            out[..., c] = 2.0 * y_mid - out[..., c]
        return out

    raster = OccupancyRaster(np.ascontiguousarray(r.occupied[::-1]), np.array(r.origin, dtype=float), r.resolution)
    meta = dict(s.meta, mirrored=not s.meta.get("mirrored", False))
    return dataclasses.replace(s, raster=raster, p_world_vertices=flip(s.p_world_vertices, (1,))[::-1].copy(),
                               configs=flip(s.configs, (1, 3)), p_world_goal=flip(s.p_world_goal, (1,)), meta=meta)
