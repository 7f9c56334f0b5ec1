"""Distance rasters for sound, cheap checks: how far a base is from free space, how deep a point is in a wall.

Both come from a Euclidean distance transform on a fine raster. A lookup at a query point can be off by at most
``error`` = one cell diagonal (half a diagonal from the query to its cell centre, half a diagonal from a cell
centre to the set it stands for), so ``value - error`` is a lower bound of the true distance: checks that reject
only when that lower bound exceeds a threshold are sound.
"""

from __future__ import annotations

import io
import math
import weakref
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.ndimage import distance_transform_edt

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.planning.regions import _hash, _scene_payload, cache_dir
from cograsp.runtime.scene.world import scene_geometry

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
        return self.lookup_xy(p[..., 0], p[..., 1])

    def lookup_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``lookup`` with the coordinates apart: x, y of any one shape [m] (saves stacking them)."""
        col = np.floor((x - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((y - self.origin[1]) / self.resolution).astype(np.int64)
        ny, nx = self.values.shape
        # on the values framed by one cell of ``outside``, every point off the grid clips onto the frame
        # (np.minimum / np.maximum: the same integers as np.clip, at a fraction of its call overhead)
        return self._framed.take(np.minimum(np.maximum(row + 1, 0), ny + 1) * (nx + 2)
                                 + np.minimum(np.maximum(col + 1, 0), nx + 1))

    @cached_property
    def _framed(self) -> np.ndarray:
        """(ny + 2) * (nx + 2) values, flat, with one cell of ``outside`` around them."""
        return np.pad(self.values, 1, constant_values=self.outside).ravel()


def lookup_on_grid(field: DistanceField, first_center: np.ndarray, step: float, shape: tuple[int, int],
                   offsets: np.ndarray) -> np.ndarray:
    """(L, ny, nx) values at ``first_center + step * (col, row) + offsets[l]`` for a regular grid of ``shape``
    (ny, nx) and offsets (L, 2) [m]: the same as ``field.lookup`` on those points. When ``step`` is a whole number
    of field cells, each offset is one strided slice of the field (no per-point arithmetic)."""
    ny, nx = shape
    offsets = np.asarray(offsets, dtype=float).reshape(-1, 2)
    slices = _grid_slices(field, first_center, step, shape, offsets)
    if slices is None:
        xs = first_center[0] + step * np.arange(nx)
        ys = first_center[1] + step * np.arange(ny)
        pts = np.stack(np.meshgrid(xs, ys), axis=-1)
        return field.lookup(pts[None] + offsets[:, None, None, :])
    out = np.empty((len(offsets), ny, nx))
    for n, cells in enumerate(slices):
        out[n] = cells
    return out


def any_above_on_grid(field: DistanceField, first_center: np.ndarray, step: float, shape: tuple[int, int],
                      offsets: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """(ny, nx) bool: ``np.any(lookup_on_grid(...) > thresholds[:, None, None], axis=0)`` for offsets (L, 2) [m]
    and thresholds (L,) [m], without the (L, ny, nx) values in memory (one slice at a time)."""
    offsets = np.asarray(offsets, dtype=float).reshape(-1, 2)
    slices = _grid_slices(field, first_center, step, shape, offsets)
    if slices is None:
        values = lookup_on_grid(field, first_center, step, shape, offsets)
        return np.any(values > np.asarray(thresholds)[:, None, None], axis=0)
    out = np.zeros(shape, dtype=bool)
    for cells, threshold in zip(slices, thresholds):
        out |= cells > threshold
    return out


def _grid_slices(field: DistanceField, first_center: np.ndarray, step: float, shape: tuple[int, int],
                 offsets: np.ndarray):
    """The field's values on the grid of ``lookup_on_grid``, one strided view (ny, nx) per offset (a
    generator), or None when ``step`` is not a whole number of field cells."""
    ny, nx = shape
    ratio = step / field.resolution
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9:
        return None
    # the field index of grid point (r, c) is floor(a + k c) = floor(a) + k c for the offset's base index a
    col0 = np.floor((first_center[0] + offsets[:, 0] - field.origin[0]) / field.resolution).astype(np.int64)
    row0 = np.floor((first_center[1] + offsets[:, 1] - field.origin[1]) / field.resolution).astype(np.int64)
    fy, fx = field.values.shape
    pad = int(max(0, -col0.min(), -row0.min(), col0.max() + k * (nx - 1) + 1 - fx,
                  row0.max() + k * (ny - 1) + 1 - fy))
    values = _padded(field, pad)
    return (values[r:r + k * (ny - 1) + 1:k, c:c + k * (nx - 1) + 1:k]
            for r, c in zip((row0 + pad).tolist(), (col0 + pad).tolist()))


_PADDED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _padded(field: DistanceField, pad: int) -> np.ndarray:
    """The field's values with ``pad`` cells of ``outside`` around them (kept per field, grown on demand)."""
    have = _PADDED.get(field)
    if have is None or have[0] < pad:
        grown = max(pad, 8)  # a little extra, so that the next call rarely pads again
        have = (grown, np.pad(field.values, grown, constant_values=field.outside))
        _PADDED[field] = have
    p0, values = have
    return values[p0 - pad:values.shape[0] - (p0 - pad), p0 - pad:values.shape[1] - (p0 - pad)]


def _grid(lower: np.ndarray, upper: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    nx = int(math.ceil((upper[0] - lower[0]) / res))
    ny = int(math.ceil((upper[1] - lower[1]) / res))
    xs = lower[0] + (np.arange(nx) + 0.5) * res
    ys = lower[1] + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1), np.array(lower, dtype=float)


_BASE_FREE: dict[str, np.ndarray] = {}


def _base_free(scene: SceneConfig, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """((ny, nx) bool: a base centred on the cell centre is free, origin (2,)). The raster costs about a second at
    1 cm and depends on the scene and the base only: it is kept per process and on disk beside the regions."""
    centers, origin = _grid(scene.lower, scene.upper, resolution)
    base = scene.robots.base
    key = "basefree-" + _hash({"v": 1, "scene": _scene_payload(scene), "resolution": resolution,
                               "footprint": base.footprint, "yaw": base.yaw, "margin": base.margin})
    free = _BASE_FREE.get(key)
    if free is None:
        free = _load_raster(key, centers.shape[:2])
    if free is None:
        free = scene_geometry(scene).base_free(centers.reshape(-1, 2)).reshape(centers.shape[:2])
        _save_raster(key, free)
    _BASE_FREE[key] = free
    return free, origin


def base_free_raster(scene: SceneConfig, resolution: float = FIELD_RESOLUTION) -> tuple[np.ndarray, np.ndarray]:
    """((ny, nx) bool: a base centred on the cell centre is free, origin (2,) [m]) over the map."""
    return _base_free(scene, resolution)


def _raster_path(key: str):
    return cache_dir().parent / "fields" / f"{key}.npz"


def _load_raster(key: str, shape: tuple[int, int]) -> np.ndarray | None:
    path = _raster_path(key)
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            bits = np.unpackbits(z["bits"])[: shape[0] * shape[1]]
    except (OSError, ValueError, KeyError):
        return None
    return bits.reshape(shape).astype(bool) if bits.size == shape[0] * shape[1] else None


def _save_raster(key: str, raster: np.ndarray) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, bits=np.packbits(raster.reshape(-1)))
    try:
        atomic_write_bytes(_raster_path(key), buf.getvalue())
    except OSError:  # a read-only cache only costs the recomputation
        pass


_WALL_FIELDS: dict[tuple, DistanceField] = {}
MAX_KEPT_WALL_FIELDS = 16   # per process: a mission or a dataset worker sees one or a few scenes


def _wall_field(kind: str, scene: SceneConfig, height: float, resolution: float) -> DistanceField:
    """``wall_depth`` or ``wall_clearance_field``, kept per process: they depend on the scene and the object's
    underside only, and a mission decides over one scene again and again (0.1-0.3 s each, measured)."""
    key = (kind, _hash({"scene": _scene_payload(scene), "height": height, "resolution": resolution}))
    field = _WALL_FIELDS.get(key)
    if field is None:
        wall, origin = _walls(scene, height, resolution)
        if kind == "depth":
            field = DistanceField(distance_transform_edt(wall) * resolution, origin, resolution, outside=np.inf)
        else:
            field = DistanceField(distance_transform_edt(~wall) * resolution, origin, resolution, outside=0.0)
        if len(_WALL_FIELDS) >= MAX_KEPT_WALL_FIELDS:
            _WALL_FIELDS.pop(next(iter(_WALL_FIELDS)))
        _WALL_FIELDS[key] = field
    return field


def _walls(scene: SceneConfig, height: float, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """((ny, nx) bool over the map grown by ``OUTSIDE_PAD``: inside an obstacle taller than ``height`` or outside
    the map, origin (2,))."""
    centers, origin = _grid(scene.lower - OUTSIDE_PAD, scene.upper + OUTSIDE_PAD, resolution)
    wall = np.any((centers < scene.lower) | (centers > scene.upper), axis=2)
    xs, ys = centers[0, :, 0], centers[:, 0, 1]
    for o in scene.obstacles_taller_than(height):
        # only the cells around the obstacle's bounding box can be inside it (a cell of slack for the contact
        # tolerance): the same cells, without testing the whole map
        lo, hi = o.polygon.vertices.min(axis=0) - resolution, o.polygon.vertices.max(axis=0) + resolution
        c0, c1 = np.searchsorted(xs, lo[0]), np.searchsorted(xs, hi[0], side="right")
        r0, r1 = np.searchsorted(ys, lo[1]), np.searchsorted(ys, hi[1], side="right")
        if c0 < c1 and r0 < r1:
            block = centers[r0:r1, c0:c1]
            wall[r0:r1, c0:c1] |= o.polygon.contains(block.reshape(-1, 2)).reshape(block.shape[:2])
    return wall, origin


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
    return _wall_field("clearance", scene, height, resolution)


def wall_depth(scene: SceneConfig, height: float, resolution: float = FIELD_RESOLUTION) -> DistanceField:
    """Depth [m] of a point inside the obstacles taller than ``height`` or outside the map (0 in free space)."""
    return _wall_field("depth", scene, height, resolution)
