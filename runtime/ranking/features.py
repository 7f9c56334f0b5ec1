"""Model inputs of the CE model, built by numpy alone: training, export checks and the onboard ranker share them.

- map: the scene's occupancy resampled onto a fixed canvas of ``CANVAS_SHAPE`` cells of ``CANVAS_RESOLUTION`` [m],
  values in [0, 1] (fraction occupied); the canvas beyond the map is occupied (robots cannot go there). Never
  jittered. The canvas covers the :class:`MapWindow` of the sample: the whole map when it fits (lower-left corners
  together), else a canvas-sized crop at full resolution around the object and its candidates, reaching toward the
  goal (so the passage between them is in view). Maps of any size and aspect are ranked this way.
- vertices (n, 6): the object polygon at the start pose and where the goal lies from it (a goal beyond the window
  is drawn in to the window's edge along the line from the object, so its direction is kept).
- candidates (m, 10): each grasp configuration, absolute and relative to its grasp point and to the object.

Coordinates are taken from the window's lower-left corner. Vertex and candidate features are standardised with the
training set's :class:`Normalisation`. The context network reads candidates as a sequence; ``canonical_order``
fixes that sequence from the content alone (around the object, then around each grasp point), so the m x m
affinity matrix does not depend on the order the candidates came in.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import ModelError
from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.sample import SituationSample

CANVAS_SHAPE = (64, 128)  # (rows along y, columns along x)
CANVAS_RESOLUTION = 0.10  # [m] per canvas cell: 6.4 m x 12.8 m
SUPERSAMPLE = 2  # raster look-ups per canvas cell and axis
VERTEX_FEATURES = ("x", "y", "x_rel", "y_rel", "goal_x_rel", "goal_y_rel")
CANDIDATE_FEATURES = ("x_r", "y_r", "x_g", "y_g", "arm_x", "arm_y", "x_r_rel", "y_r_rel", "x_g_rel", "y_g_rel")
SAME_GRASP_TOLERANCE = 1e-6  # [m] grasp points equal after rounding to this are one grasp point
WINDOW_MARGIN = 1.0  # [m] kept in view around the object and every candidate's base and grasp point


class Normalisation(NamedTuple):
    """Feature standardisation fitted on the training split: ``(raw - mean) / std``."""

    vertex_mean: np.ndarray
    vertex_std: np.ndarray
    candidate_mean: np.ndarray
    candidate_std: np.ndarray

    def to_dict(self) -> dict:
        return {k: [float(x) for x in v] for k, v in self._asdict().items()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalisation:
        try:
            n = cls(**{k: np.asarray(d[k], dtype=np.float64) for k in cls._fields})
        except (KeyError, TypeError) as exc:
            raise ModelError(f"input normalisation is incomplete (needs {', '.join(cls._fields)}): {exc}") from None
        if n.vertex_mean.shape != (len(VERTEX_FEATURES),) or n.candidate_mean.shape != (len(CANDIDATE_FEATURES),):
            raise ModelError(f"input normalisation has {n.vertex_mean.shape} vertex and {n.candidate_mean.shape}"
                             f" candidate features (expected {len(VERTEX_FEATURES)} and {len(CANDIDATE_FEATURES)})")
        return n

    @classmethod
    def identity(cls) -> Normalisation:
        nv, nc = len(VERTEX_FEATURES), len(CANDIDATE_FEATURES)
        return cls(np.zeros(nv), np.ones(nv), np.zeros(nc), np.ones(nc))


class ModelInputs(NamedTuple):
    """Float32 arrays in the model's layout (batch of one) and the order the candidates were put in.

    Attributes:
        map: (1, 1, H, W) canvas in [0, 1].
        vertices: (1, n, 6) standardised vertex features.
        candidates: (1, m, 10) standardised candidate features, rows in canonical order.
        order: (m,) ``candidates[0, k]`` is input row ``order[k]``.
    """

    map: np.ndarray
    vertices: np.ndarray
    candidates: np.ndarray
    order: np.ndarray


class MapWindow(NamedTuple):
    """The part of the map the model sees, world frame.

    Attributes:
        origin: (2,) lower-left corner [m]; the raster's own origin when the whole map fits the canvas.
        size: (width, height) [m] of the canvas.
    """

    origin: np.ndarray
    size: tuple[float, float]

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(...,) bool: points (..., 2) [m] inside the window."""
        q = np.asarray(p, dtype=float) - self.origin
        return np.all((q >= -tol) & (q <= np.asarray(self.size) + tol), axis=-1)

    def pull_in(self, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
        """(2,) the point of the segment ``p_from`` -> ``p_to`` [m] nearest ``p_to`` that lies in the window
        (``p_to`` itself when inside; ``p_from`` must be inside)."""
        a, b = np.asarray(p_from, dtype=float), np.asarray(p_to, dtype=float)
        d = b - a
        t = 1.0
        lo, hi = self.origin, self.origin + np.asarray(self.size)
        for k in range(2):
            if d[k] > 1e-12:
                t = min(t, (hi[k] - a[k]) / d[k])
            elif d[k] < -1e-12:
                t = min(t, (lo[k] - a[k]) / d[k])
        return a + max(t, 0.0) * d


def map_window(sample: SituationSample, shape: tuple[int, int] = CANVAS_SHAPE,
               resolution: float = CANVAS_RESOLUTION) -> MapWindow:
    """The canvas-sized window of ``sample``'s map that the model sees (see the module docstring).

    Along an axis where the map fits, the window starts at the map's corner. Along a longer axis it keeps
    ``WINDOW_MARGIN`` around the object and every candidate, is centred on that span and the goal when both fit,
    else reaches from the object's span toward the goal; it stays on the map and on the canvas grid.

    Raises ModelError when the object and its candidates alone span more than the canvas."""
    r = sample.raster
    cap = np.array([shape[1] * resolution, shape[0] * resolution])
    map_lo = np.asarray(r.origin, dtype=float)
    map_size = np.array([r.shape[1], r.shape[0]], dtype=float) * r.resolution
    G = np.asarray(sample.configs, dtype=float).reshape(-1, 4)
    keep = np.concatenate([np.asarray(sample.p_world_vertices, dtype=float).reshape(-1, 2), G[:, :2], G[:, 2:]])
    goal = np.asarray(sample.p_world_goal, dtype=float)
    origin = map_lo.copy()
    for k, axis in enumerate("xy"):
        if map_size[k] <= cap[k] + 1e-9:
            continue
        k_lo, k_hi = keep[:, k].min() - WINDOW_MARGIN, keep[:, k].max() + WINDOW_MARGIN
        if k_hi - k_lo > cap[k] + 1e-9:
            raise ModelError(f"the object and its grasp candidates span {k_hi - k_lo - 2 * WINDOW_MARGIN:.2f} m"
                             f" along {axis} (plus {WINDOW_MARGIN} m on each side), more than the model's canvas"
                             f" of {cap[k]:.2f} m")
        lo, hi = min(k_lo, goal[k]), max(k_hi, goal[k])
        if hi - lo <= cap[k]:
            start = 0.5 * (lo + hi) - 0.5 * cap[k]
        elif goal[k] > k_hi:
            start = k_lo
        else:
            start = k_hi - cap[k]
        # whole canvas cells from the map's corner (the raster's cells then fall on the canvas as in training),
        # on the map: the margin shrinks by at most half a cell
        cells = np.clip(np.round((start - map_lo[k]) / resolution), 0,
                        np.floor((map_size[k] - cap[k]) / resolution + 1e-9))
        origin[k] = float(map_lo[k] + cells * resolution)
    return MapWindow(origin, (float(cap[0]), float(cap[1])))


def map_canvas(raster: OccupancyRaster, shape: tuple[int, int] = CANVAS_SHAPE,
               resolution: float = CANVAS_RESOLUTION, origin: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 fraction of each canvas cell that the raster marks occupied (1 beyond the raster).

    ``origin``: the canvas's lower-left corner [m] (a :class:`MapWindow`'s), by default the raster's own.

    Raises ModelError when the map does not fit on a canvas placed at the raster's own corner."""
    ny, nx = raster.shape
    if origin is None:
        size = (nx * raster.resolution, ny * raster.resolution)
        cap = (shape[1] * resolution, shape[0] * resolution)
        if size[0] > cap[0] + 1e-9 or size[1] > cap[1] + 1e-9:
            raise ModelError(f"map of {size[0]:.2f} x {size[1]:.2f} m does not fit the model's canvas of"
                             f" {cap[0]:.2f} x {cap[1]:.2f} m ({shape[1]} x {shape[0]} cells of {resolution} m);"
                             " give the window's origin (map_window) to crop it")
        shift = np.zeros(2)
    else:
        shift = np.asarray(origin, dtype=float) - np.asarray(raster.origin, dtype=float)
    s = SUPERSAMPLE
    offs = (np.arange(s) + 0.5) / s
    xs = ((np.arange(shape[1])[:, None] + offs[None, :]) * resolution).reshape(-1) + shift[0]
    ys = ((np.arange(shape[0])[:, None] + offs[None, :]) * resolution).reshape(-1) + shift[1]
    col = np.floor(xs / raster.resolution).astype(int)
    row = np.floor(ys / raster.resolution).astype(int)
    inside_c, inside_r = (col >= 0) & (col < nx), (row >= 0) & (row < ny)
    occ = np.ones((len(ys), len(xs)), dtype=np.float32)
    grid = raster.occupied.astype(np.float32)
    occ[np.ix_(inside_r, inside_c)] = grid[np.ix_(row[inside_r], col[inside_c])]
    return occ.reshape(shape[0], s, shape[1], s).mean(axis=(1, 3))


def sample_canvas(sample: SituationSample, window: MapWindow | None = None) -> np.ndarray:
    """(H, W) the canvas of ``sample``'s map window (computed when not given)."""
    window = map_window(sample) if window is None else window
    return map_canvas(sample.raster, origin=window.origin)


def raw_vertex_features(sample: SituationSample, window: MapWindow | None = None) -> np.ndarray:
    """(n, 6) vertex features [m] before standardisation (``VERTEX_FEATURES``), from the window's corner."""
    window = map_window(sample) if window is None else window
    o = window.origin
    p_world_v = np.asarray(sample.p_world_vertices, dtype=float)
    p_world_goal = window.pull_in(p_world_v.mean(axis=0), sample.p_world_goal)
    v = p_world_v - o
    c = v.mean(axis=0)
    g = p_world_goal - o
    return np.concatenate([v, v - c, np.broadcast_to(g - c, v.shape)], axis=1)


def raw_candidate_features(sample: SituationSample, window: MapWindow | None = None) -> np.ndarray:
    """(m, 10) candidate features [m] before standardisation (``CANDIDATE_FEATURES``), from the window's corner."""
    window = map_window(sample) if window is None else window
    o = window.origin
    G = np.asarray(sample.configs, dtype=float)
    base, grasp = G[:, :2] - o, G[:, 2:] - o
    c = (np.asarray(sample.p_world_vertices, dtype=float) - o).mean(axis=0)
    return np.concatenate([base, grasp, grasp - base, base - c, grasp - c], axis=1)


def canonical_order(sample: SituationSample) -> np.ndarray:
    """(m,) permutation: candidates by the angle of their grasp point about the object's vertex centroid, then by
    the angle of their base about the grasp point (angles rounded to 1e-6 rad, ties by input row)."""
    G = np.asarray(sample.configs, dtype=float)
    c = np.asarray(sample.p_world_vertices, dtype=float).mean(axis=0)
    a_grasp = np.round(np.arctan2(G[:, 3] - c[1], G[:, 2] - c[0]), 6)
    a_base = np.round(np.arctan2(G[:, 1] - G[:, 3], G[:, 0] - G[:, 2]), 6)
    return np.lexsort((np.arange(len(G)), a_base, a_grasp))


def check_sample(sample: SituationSample) -> None:
    """Raise ModelError for inputs no model can rank: m < 2, NaN or infinite values, wrong shapes."""
    G = np.asarray(sample.configs)
    if G.ndim != 2 or G.shape[1] != 4:
        raise ModelError(f"candidate configurations must be (m, 4) = (x_r, y_r, x_g, y_g), got shape {G.shape}")
    if len(G) < 2:
        raise ModelError(f"need at least 2 grasp candidates to rank pairs, got m = {len(G)}")
    V = np.asarray(sample.p_world_vertices)
    if V.ndim != 2 or V.shape[1] != 2 or len(V) < 3:
        raise ModelError(f"object polygon must be (n >= 3, 2) vertices, got shape {V.shape}")
    for name, a in (("candidate configurations", G), ("object vertices", V), ("goal", sample.p_world_goal)):
        bad = ~np.isfinite(np.asarray(a, dtype=float))
        if bad.any():
            raise ModelError(f"{name} hold {int(bad.sum())} NaN or infinite values (first at index "
                             f"{tuple(int(i) for i in np.argwhere(bad)[0])})")


def build_inputs(sample: SituationSample, norm: Normalisation, canvas: np.ndarray | None = None,
                 window: MapWindow | None = None) -> ModelInputs:
    """The model inputs of one sample (``canvas``: a precomputed :func:`sample_canvas` of its ``window``)."""
    check_sample(sample)
    window = map_window(sample) if window is None else window
    order = canonical_order(sample)
    vert = (raw_vertex_features(sample, window) - norm.vertex_mean) / norm.vertex_std
    cand = (raw_candidate_features(sample, window)[order] - norm.candidate_mean) / norm.candidate_std
    grid = sample_canvas(sample, window) if canvas is None else canvas
    return ModelInputs(grid[None, None].astype(np.float32), vert[None].astype(np.float32),
                       cand[None].astype(np.float32), order)


def fit_normalisation(samples) -> Normalisation:
    """Per-feature mean and std over every vertex and candidate of ``samples`` (std floored at 1e-3)."""
    v = np.concatenate([raw_vertex_features(s) for s in samples])
    c = np.concatenate([raw_candidate_features(s) for s in samples])
    return Normalisation(v.mean(0), np.maximum(v.std(0), 1e-3), c.mean(0), np.maximum(c.std(0), 1e-3))


def grasp_ids(configs: np.ndarray) -> np.ndarray:
    """(m,) int: one id per grasp point (equal after rounding to ``SAME_GRASP_TOLERANCE``), in input order."""
    g = np.round(np.asarray(configs, dtype=float)[:, 2:] / SAME_GRASP_TOLERANCE).astype(np.int64)
    if len(g) == 0:
        return np.zeros(0, dtype=np.int64)
    g -= g.min(axis=0)
    if g.max(initial=0) < 2**31:  # one int64 key per point: a 1-D unique is much faster than a row-wise one
        _, ids = np.unique(g[:, 0] << 32 | g[:, 1], return_inverse=True)
    else:
        _, ids = np.unique(g, axis=0, return_inverse=True)
    return ids.reshape(-1)


def same_grasp_mask(configs: np.ndarray) -> np.ndarray:
    """(m, m) bool: candidates i, j grip the same grasp point (two grippers cannot share one); diagonal True."""
    ids = grasp_ids(configs)
    return ids[:, None] == ids[None, :]


def canvas_extent(shape: tuple[int, int] = CANVAS_SHAPE, resolution: float = CANVAS_RESOLUTION) -> tuple[float, float]:
    """(width, height) [m] of the canvas."""
    return (shape[1] * resolution, shape[0] * resolution)

