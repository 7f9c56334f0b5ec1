"""Goal rules: which room a situation carries its object to.

"Across the passage" (paper Sec. IV-A) is decided on the map of walls alone: close every opening narrower than
``2 * PASSAGE_CLOSING_RADIUS`` (keep only cells at least that far from walls and map edges), split what is left
into connected areas, and call a room across when it lies in another area than the start. Of those rooms, the
unoccupied one nearest the start (straight-line distance) is the goal.
"""

from __future__ import annotations

import weakref
from collections import deque

import numpy as np

from cograsp.runtime.config.scenes import Room, SceneConfig
from cograsp.runtime.geometry.polygon import distance_to_boundary
from cograsp.runtime.geometry.raster import rasterize

PASSAGE_CLOSING_RADIUS = 0.6  # [m] openings narrower than 1.2 m count as passages between areas


def wall_clearance(scene: SceneConfig, points: np.ndarray) -> np.ndarray:
    """(n,) distance [m] from points (n, 2) to the nearest wall or map edge (0 inside a wall)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    d = np.min(np.concatenate([p - scene.lower, scene.upper - p], axis=1), axis=1)
    for o in scene.obstacles:
        if o.kind != "wall":
            continue
        inside = o.polygon.contains(p)
        d = np.minimum(d, np.where(inside, 0.0, distance_to_boundary(o.polygon.vertices, p)))
    return np.maximum(d, 0.0)


def area_labels(scene: SceneConfig, radius: float = PASSAGE_CLOSING_RADIUS) -> tuple[np.ndarray, object]:
    """Connected areas of the map with passages closed: ((ny, nx) int labels, -1 where closed; the raster)."""
    grid = rasterize([], scene.lower, scene.upper, scene.resolution)
    centers = grid.cell_centers()
    ny, nx = grid.shape
    open_cells = (wall_clearance(scene, centers.reshape(-1, 2)) >= radius).reshape(ny, nx)
    labels = np.full((ny, nx), -1, dtype=int)
    next_label = 0
    for r0, c0 in zip(*np.nonzero(open_cells)):
        if labels[r0, c0] >= 0:
            continue
        labels[r0, c0] = next_label
        queue = deque([(r0, c0)])
        while queue:
            r, c = queue.popleft()
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= rr < ny and 0 <= cc < nx and open_cells[rr, cc] and labels[rr, cc] < 0:
                    labels[rr, cc] = next_label
                    queue.append((rr, cc))
        next_label += 1
    return labels, grid


def _label_near(labels: np.ndarray, grid, p: np.ndarray) -> int:
    """Label of the open cell nearest ``p`` (a table or room centre may sit in a closed cell)."""
    rows, cols = np.nonzero(labels >= 0)
    if len(rows) == 0:
        return -1
    centers = grid.cell_centers()[rows, cols]
    k = int(np.argmin(np.linalg.norm(centers - p, axis=1)))
    return int(labels[rows[k], cols[k]])


def rooms_across(scene: SceneConfig, p_world_start: np.ndarray) -> list[Room]:
    """Unoccupied rooms in another area than ``p_world_start`` (2,), nearest first."""
    labels, grid = _cached_labels(scene)
    p0 = np.asarray(p_world_start, dtype=float)
    start = _label_near(labels, grid, p0)
    found = [r for r in scene.rooms if not r.occupied and _label_near(labels, grid, np.asarray(r.center)) != start]
    return sorted(found, key=lambda r: float(np.linalg.norm(np.asarray(r.center) - p0)))


def nearest_room_across(scene: SceneConfig, p_world_start: np.ndarray) -> Room | None:
    """The goal rule ``nearest_room_across``: see the module docstring. None if no room qualifies."""
    rooms = rooms_across(scene, p_world_start)
    return rooms[0] if rooms else None


_LABELS: weakref.WeakKeyDictionary[SceneConfig, tuple[np.ndarray, object]] = weakref.WeakKeyDictionary()


def _cached_labels(scene: SceneConfig):
    # datasets ask once per situation; the labelling depends on the scene only
    if scene not in _LABELS:
        _LABELS[scene] = area_labels(scene)
    return _LABELS[scene]
