"""Convex free regions in R^2 for one base's approach: the scene's base regions, cut around what else stands in
the way (the object on its table, the other robot), plus regions grown along a coarse grid path where the cover
leaves a gap (the lab passage is ~6 cm wide in the base's configuration space).

* The scene part reuses ``cograsp.runtime.planning.regions``: its cached cover (``base_regions``) and Iris
  (``BaseRegionBuilder.grow``). Regions grown here are collision-free for the scene alone too, so they are kept in
  an in-process library per scene and reused by later approaches.
* Extra obstacles vary per call: every region that meets one is replaced by its pieces beyond each face of that
  obstacle (``region & {a_i x >= b_i}``), which are convex and together cover the region minus the obstacle.
"""

from __future__ import annotations

import logging
import weakref
from typing import NamedTuple

import numpy as np

from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.geometry.convex import ConvexPolygon
from cograsp.runtime.planning.regions import (
    BASE_REGION_MARGIN,
    BaseRegionBuilder,
    RegionLibrary,
    RegionSet,
    base_regions,
)

log = logging.getLogger(__name__)

GRID_STEP = 0.02        # [m] coarse path grid: 3 points across the lab passage's C-space width
MIN_PIECE_RADIUS = 0.01  # [m] pieces of a cut region thinner than this are dropped
MAX_GROWN = 40          # regions grown for one approach before giving up
CLEARANCE_WEIGHT = 0.05  # [m] grid path cost per step: length * (1 + weight / clearance), away from obstacles


def grown_box() -> ConvexPolygon:
    """The square that grows C-space obstacles by the region margin (as ``BaseRegionBuilder`` does)."""
    return ConvexPolygon.box((0, 0), (2 * BASE_REGION_MARGIN, 2 * BASE_REGION_MARGIN))


class ApproachRegionBuilder(BaseRegionBuilder):
    """``BaseRegionBuilder`` with extra C-space obstacles (convex polygons of base centres that collide), each
    grown by the region margin like the scene's."""

    def __init__(self, scene: SceneConfig, extra_cspace: list[ConvexPolygon]):
        from pydrake.geometry.optimization import HPolyhedron, VPolytope

        super().__init__(scene)
        self.extra_polygons = [p.minkowski_sum(grown_box()) for p in extra_cspace]
        for poly in self.extra_polygons:
            h = HPolyhedron(VPolytope(poly.vertices.T))
            self.obstacle_polygons.append(poly)
            self.obstacles.append(h)
            # the parent keeps obstacles shrunk by a micrometre for its exact region check
            self._obstacle_interiors.append(HPolyhedron(h.A(), h.b() - 1e-6 * np.linalg.norm(h.A(), axis=1)))


_SCENE_LIBRARY: weakref.WeakKeyDictionary[SceneConfig, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = (
    weakref.WeakKeyDictionary())


def scene_regions(scene: SceneConfig) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(A, b, seed) of every region known to be free of the scene's obstacles: the cached cover, then the regions
    grown for earlier approaches in this process."""
    regions = _SCENE_LIBRARY.get(scene)
    if regions is None:
        cover = base_regions(scene)
        regions = _SCENE_LIBRARY[scene] = [(A, b, s) for A, b, s in zip(cover.A, cover.b, cover.seeds)]
    return regions


def _radius(A: np.ndarray, b: np.ndarray) -> float:
    """Chebyshev radius [m] of {A x <= b} (rows of A unit), -inf when empty."""
    from pydrake.geometry.optimization import HPolyhedron

    h = HPolyhedron(A, b)
    if h.IsEmpty():
        return -np.inf
    c = h.ChebyshevCenter()
    return float(np.min(b - A @ c))


def cut_region(A: np.ndarray, b: np.ndarray, obstacles: list[ConvexPolygon]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex pieces whose union is {A x <= b} minus the (open) obstacles, slivers thinner than
    ``MIN_PIECE_RADIUS`` dropped."""
    pieces = [(A, b)]
    for poly in obstacles:
        Ao, bo = poly.halfplanes
        out = []
        for Ap, bp in pieces:
            if _radius(np.vstack([Ap, Ao]), np.r_[bp, bo]) <= 1e-9:  # apart from the obstacle (or touching)
                out.append((Ap, bp))
                continue
            for a, bo_k in zip(Ao, bo):
                An, bn = np.vstack([Ap, -a[None]]), np.r_[bp, -bo_k]
                if _radius(An, bn) >= MIN_PIECE_RADIUS:
                    out.append((An, bn))
        pieces = out
    return pieces


def grid_cells(builder: BaseRegionBuilder, step: float = GRID_STEP) -> int:
    """How many cells ``coarse_path`` searches on ``builder``'s map (what its work is counted in)."""
    nx = int(np.floor((builder.hi[0] - builder.lo[0] + 1e-9) / step)) + 1
    ny = int(np.floor((builder.hi[1] - builder.lo[1] + 1e-9) / step)) + 1
    return nx * ny


def _holds(A: np.ndarray, b: np.ndarray, points: np.ndarray) -> bool:
    return bool(np.any(np.all(points @ A.T <= b[None, :] + 1e-12, axis=1)))


class CoarsePath(NamedTuple):
    """A grid path of free base centres (n, 2) [m] from start to goal, or None with the reason."""

    points: np.ndarray | None
    reason: str


def coarse_path(builder: BaseRegionBuilder, p_start: np.ndarray, p_goal: np.ndarray,
                step: float = GRID_STEP) -> CoarsePath:
    """Shortest 8-connected grid path between the free grid cells nearest to ``p_start`` and ``p_goal``, with a
    cost that keeps it off the obstacles (Dijkstra, scipy)."""
    from scipy.ndimage import distance_transform_edt
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    xs = np.arange(builder.lo[0], builder.hi[0] + 1e-9, step)
    ys = np.arange(builder.lo[1], builder.hi[1] + 1e-9, step)
    nx, ny = len(xs), len(ys)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    free = builder.is_free(grid).reshape(nx, ny)
    clearance = distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * step
    index = -np.ones((nx, ny), dtype=np.int64)
    index[free] = np.arange(int(free.sum()))
    cells = np.argwhere(free)
    rows, cols, cost = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        i2, j2 = cells[:, 0] + di, cells[:, 1] + dj
        ok = (i2 >= 0) & (i2 < nx) & (j2 >= 0) & (j2 < ny)
        a, i2, j2 = cells[ok], i2[ok], j2[ok]
        ok = free[i2, j2]
        a, i2, j2 = a[ok], i2[ok], j2[ok]
        mean_clear = 0.5 * (clearance[a[:, 0], a[:, 1]] + clearance[i2, j2])
        rows.append(index[a[:, 0], a[:, 1]])
        cols.append(index[i2, j2])
        cost.append(step * np.hypot(di, dj) * (1.0 + CLEARANCE_WEIGHT / mean_clear))
    n = len(cells)
    graph = coo_matrix((np.concatenate(cost), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    pts = grid.reshape(nx, ny, 2)[free]

    def nearest(p):
        d = np.linalg.norm(pts - p, axis=1)
        k = int(np.argmin(d))
        return k, float(d[k])

    (s, ds), (g, dg) = nearest(p_start), nearest(p_goal)
    if max(ds, dg) > 3 * step:
        return CoarsePath(None, "no free grid cell near the " + ("start" if ds > dg else "goal"))
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return CoarsePath(None, "start and goal lie in different connected parts of the free space")
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    path = pts[chain[::-1]]
    return CoarsePath(np.vstack([p_start, path, p_goal]), "")


class ApproachRegions:
    """The regions of one approach: the scene library cut by the extra obstacles, grown where needed. Only the
    pieces that hold a point of ``near`` (the approach's grid path; default: every piece) are kept: no other can
    hold the path, and the library's set-up (bounding boxes, adjacency) grows with its size."""

    def __init__(self, scene: SceneConfig, extra_cspace: list[ConvexPolygon], near: np.ndarray | None = None):
        self.scene = scene
        self.builder = ApproachRegionBuilder(scene, extra_cspace)
        self.grown = 0
        self.near = near
        cut: list[tuple[np.ndarray, np.ndarray]] = []
        for A, b, _ in scene_regions(scene):
            if near is None or _holds(A, b, near):
                cut += [(Ap, bp) for Ap, bp in cut_region(A, b, self.builder.extra_polygons)
                        if near is None or _holds(Ap, bp, near)]
        self.library = RegionLibrary(RegionSet((), (), np.zeros((0, 2))))
        for A, b in cut:
            self.library.add(A, b, np.zeros(2))

    def connected(self, p_start: np.ndarray, p_goal: np.ndarray) -> bool:
        """Whether a region holds each point and the region graph joins them."""
        inside = self.library.contains(np.stack([p_start, p_goal]))
        if len(self.library) == 0 or not inside[:, 0].any() or not inside[:, 1].any():
            return False
        adj = self.library._adj
        seen = set(np.flatnonzero(inside[:, 0]).tolist())
        todo = list(seen)
        while todo:
            k = todo.pop()
            for j in np.flatnonzero(adj[k]):
                if int(j) not in seen:
                    seen.add(int(j))
                    todo.append(int(j))
        return bool(seen & set(np.flatnonzero(inside[:, 1]).tolist()))

    def grow_along(self, points: np.ndarray, budget=None) -> str:
        """Grow regions until a chain of intersecting regions holds ``points`` (n, 2); '' or why not. Each region
        grown is spent from ``budget`` (a ``cograsp.runtime.mission.budget.Budget``, unit ``regions_grown``)."""
        for _ in range(MAX_GROWN):
            runs, t = self.library.runs(points)
            if runs is not None:
                return ""
            if budget is not None:
                budget.spend("regions_grown", 1, f"near ({points[t][0]:.3f}, {points[t][1]:.3f})")
            ok = False
            if t > 0:
                ok = self._grow(points[t], points[[t - 1, t]])
            ok = ok or self._grow(points[t], None)
            if not ok:
                return f"no free region holds the path near ({points[t][0]:.3f}, {points[t][1]:.3f})"
        return f"gave up after growing {MAX_GROWN} regions"

    def _grow(self, seed: np.ndarray, contain: np.ndarray | None) -> bool:
        grown = self.builder.grow(seed, contain)
        if grown is None:
            return False
        A, b = grown
        self.grown += 1
        self.library.add(A, b, seed)
        # free of the extras too, so of the scene alone: later approaches in this scene start with it
        scene_regions(self.scene).append((A, b, np.asarray(seed, dtype=float)))
        return True

    def polyhedra(self, indices: list[int] | None = None) -> list:
        """HPolyhedra of the library's regions (``indices``, in that order; default all)."""
        from pydrake.geometry.optimization import HPolyhedron

        indices = range(len(self.library)) if indices is None else indices
        return [HPolyhedron(*self.library.region(k)) for k in indices]
