"""Distance rasters for sound, cheap checks: how far a base is from free space, how deep a point is in a wall.

Both come from a Euclidean distance transform on a fine raster. A lookup at a query point can be off by at most
``error`` = one cell diagonal (half a diagonal from the query to its cell centre, half a diagonal from a cell
centre to the set it stands for), so ``value - error`` is a lower bound of the true distance: checks that reject
only when that lower bound exceeds a threshold are sound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from runtime.config.scenes import SceneConfig
from runtime.scene.world import scene_geometry

FIELD_RESOLUTION = 0.025  # [m]
OUTSIDE_PAD = 1.0          # [m] the wall field extends this far beyond the map (outside the map is wall)


@dataclass(frozen=True, eq=False)
class DistanceField:
    """values (ny, nx) [m] on cells of ``resolution`` from ``origin``; lookups outside the grid give ``outside``."""

    values: np.ndarray
    origin: np.ndarray
    resolution: float
    outside: float
    nearest: np.ndarray | None = None  # (2, ny, nx) row, col of the nearest zero cell, when kept

    @property
    def error(self) -> float:
        """Bound on |lookup - true distance| [m]."""
        return self.resolution * math.sqrt(2.0)

    def _cells(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        ny, nx = self.values.shape
        return row, col, (row >= 0) & (row < ny) & (col >= 0) & (col < nx)

    def nearest_zero(self, points: np.ndarray) -> np.ndarray:
        """(n, 2) centre of the nearest cell where the field is 0 (e.g. the nearest free base place) [m]."""
        if self.nearest is None:
            raise ValueError("this field keeps no nearest-cell indices")
        p = np.atleast_2d(np.asarray(points, dtype=float))
        row, col, inside = self._cells(p)
        row, col = np.clip(row, 0, self.values.shape[0] - 1), np.clip(col, 0, self.values.shape[1] - 1)
        r, c = self.nearest[0, row, col], self.nearest[1, row, col]
        return np.stack([self.origin[0] + (c + 0.5) * self.resolution, self.origin[1] + (r + 0.5) * self.resolution],
                        axis=-1)

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """(...) values at points (..., 2) [m] (nearest cell)."""
        p = np.asarray(points, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        ny, nx = self.values.shape
        inside = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
        flat = np.clip(row, 0, ny - 1) * nx + np.clip(col, 0, nx - 1)
        return np.where(inside, self.values.ravel().take(flat), self.outside)


def _grid(lower: np.ndarray, upper: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    nx = int(math.ceil((upper[0] - lower[0]) / res))
    ny = int(math.ceil((upper[1] - lower[1]) / res))
    xs = lower[0] + (np.arange(nx) + 0.5) * res
    ys = lower[1] + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1), np.array(lower, dtype=float)


def _base_free(scene: SceneConfig, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """((ny, nx) bool: a base centred on the cell centre is free, origin (2,))."""
    centers, origin = _grid(scene.lower, scene.upper, resolution)
    return scene_geometry(scene).base_free(centers.reshape(-1, 2)).reshape(centers.shape[:2]), origin


def _walls(scene: SceneConfig, height: float, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """((ny, nx) bool over the map grown by ``OUTSIDE_PAD``: inside an obstacle taller than ``height`` or outside
    the map, origin (2,))."""
    centers, origin = _grid(scene.lower - OUTSIDE_PAD, scene.upper + OUTSIDE_PAD, resolution)
    flat = centers.reshape(-1, 2)
    wall = np.any((flat < scene.lower) | (flat > scene.upper), axis=1)
    for o in scene.obstacles_taller_than(height):
        wall |= o.polygon.contains(flat)
    return wall.reshape(centers.shape[:2]), origin


def base_free_distance(scene: SceneConfig, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Distance [m] from a point to the nearest base centre whose footprint (with margin) is free."""
    free, origin = _base_free(scene, resolution)
    if not free.any():
        return DistanceField(np.full(free.shape, np.inf), origin, resolution, np.inf)
    values, nearest = distance_transform_edt(~free, return_indices=True)
    return DistanceField(values * resolution, origin, resolution, outside=np.inf, nearest=nearest)


def base_clear_places(scene: SceneConfig, clearance: float, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Distance [m] from a point to the nearest base centre that keeps ``clearance`` [m] from every obstacle
    (with footprint and margin) and from the map edge; ``nearest_zero`` gives that place."""
    free, origin = _base_free(scene, resolution)
    clear = distance_transform_edt(free) * resolution >= clearance
    if not clear.any():
        clear = free
    values, nearest = distance_transform_edt(~clear, return_indices=True)
    return DistanceField(values * resolution, origin, resolution, outside=np.inf, nearest=nearest)


def base_clearance(scene: SceneConfig, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Distance [m] from a free base place to the nearest place where the base (footprint + margin) collides."""
    free, origin = _base_free(scene, resolution)
    return DistanceField(distance_transform_edt(free) * resolution, origin, resolution, outside=0.0)


def wall_clearance_field(scene: SceneConfig, height: float, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Distance [m] from a point to the nearest obstacle taller than ``height`` or to the map edge."""
    wall, origin = _walls(scene, height, resolution)
    return DistanceField(distance_transform_edt(~wall) * resolution, origin, resolution, outside=0.0)


def wall_depth(scene: SceneConfig, height: float, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Depth [m] of a point inside the obstacles taller than ``height`` or outside the map (0 in free space)."""
    wall, origin = _walls(scene, height, resolution)
    return DistanceField(distance_transform_edt(wall) * resolution, origin, resolution, outside=np.inf)
