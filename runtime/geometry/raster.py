"""Occupancy rasters: the CE model's map input and the background of every plot."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from cograsp.runtime.geometry.convex import ConvexPolygon


@dataclass(frozen=True, eq=False)
class OccupancyRaster:
    """A grid over the scene bounds.

    Attributes:
        occupied: (ny, nx) bool; row 0 is the lowest y (world y grows with the row index), column 0 the lowest x.
        origin: (2,) world position [m] of the grid's lower-left corner.
        resolution: cell side [m].
    """

    occupied: np.ndarray
    origin: np.ndarray
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m], for ``imshow(..., origin="lower", extent=...)``."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.resolution, y0, y0 + ny * self.resolution)

    def cell_centers(self) -> np.ndarray:
        """(ny, nx, 2) world positions [m] of the cell centres."""
        ny, nx = self.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.resolution
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)

    def cell_of(self, p_world: np.ndarray) -> np.ndarray:
        """(n, 2) integer (row, col) of points (n, 2); may lie outside the grid."""
        p = np.asarray(p_world, dtype=float).reshape(-1, 2)
        col = np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(int)
        return np.stack([row, col], axis=1)


def rasterize(
    polygons: Iterable[ConvexPolygon], lower: np.ndarray, upper: np.ndarray, resolution: float
) -> OccupancyRaster:
    """Mark every cell whose centre lies inside (or on) one of ``polygons``.

    The grid covers ``[lower, upper]`` with ``ceil(extent / resolution)`` cells per axis.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    nx = int(math.ceil((upper[0] - lower[0]) / resolution - 1e-9))
    ny = int(math.ceil((upper[1] - lower[1]) / resolution - 1e-9))
    empty = OccupancyRaster(np.zeros((ny, nx), dtype=bool), lower, resolution)
    centers = empty.cell_centers().reshape(-1, 2)
    occupied = np.zeros(len(centers), dtype=bool)
    for poly in polygons:
        lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
        near = np.all((centers >= lo) & (centers <= hi), axis=1)  # bounding-box cull first
        idx = np.flatnonzero(near)
        if len(idx):
            occupied[idx[poly.contains(centers[idx])]] = True
    grid = occupied.reshape(ny, nx)
    grid.flags.writeable = False
    return OccupancyRaster(grid, lower, resolution)
