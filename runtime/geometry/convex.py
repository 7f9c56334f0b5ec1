"""Convex polygons in both vertex and half-plane form, with vectorised point and segment queries.

Everything that collides in cograsp (obstacle boxes, base footprints, convex pieces of the object) is a
:class:`ConvexPolygon`; the base configuration-space obstacles are Minkowski sums of them.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from cograsp.runtime.errors import GeometryError
from cograsp.runtime.geometry.transforms import rotation

_EPS = 1e-12
_SNAP = 1e-9   # [m] hull input is snapped to this grid, so that round-off cannot reorder near-vertical sides
_TOUCH = 1e-12  # [m] boundary tolerance: points this close to a face count as on it (normalised normals round)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (k, 2) of points (n, 2), collinear points dropped (Andrew's monotone chain)."""
    raw = np.asarray(points, dtype=float).reshape(-1, 2)
    # order by coordinates snapped to a fine grid (round-off must not reorder a near-vertical side), keep the
    # original coordinates
    _, first = np.unique(np.round(raw / _SNAP), axis=0, return_index=True)
    pts = raw[np.sort(first)]
    keys = np.round(pts / _SNAP)
    pts = pts[np.lexsort((keys[:, 1], keys[:, 0]))]
    if len(pts) < 3:
        raise GeometryError(f"convex hull needs at least 3 distinct points, got {len(pts)}")

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= _EPS:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= _EPS:
            upper.pop()
        upper.append(p)
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 3:
        raise GeometryError("convex hull of collinear points has no area")
    return hull


class ConvexPolygon:
    """A convex polygon: vertices (k, 2) counter-clockwise [m], and half-planes ``A p <= b``.

    Rows of ``A`` are the outward unit normals of the edges (edge i runs from vertex i to vertex i + 1).
    """

    def __init__(self, vertices: np.ndarray):
        v = np.asarray(vertices, dtype=float).reshape(-1, 2)
        if len(v) < 3:
            raise GeometryError(f"a convex polygon needs at least 3 vertices, got {len(v)}")
        self.vertices = v
        self.vertices.flags.writeable = False

    @classmethod
    def box(cls, center, size, yaw: float = 0.0) -> ConvexPolygon:
        """An oriented rectangle: ``center`` (2,) [m], ``size`` (2,) full side lengths [m], ``yaw`` [rad]."""
        hx, hy = 0.5 * float(size[0]), 0.5 * float(size[1])
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return cls(corners @ rotation(yaw).T + np.asarray(center, dtype=float))

    @classmethod
    def hull(cls, points: np.ndarray) -> ConvexPolygon:
        return cls(convex_hull(points))

    @cached_property
    def halfplanes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A (k, 2), b (k,))`` with ``A p <= b`` inside; rows of A are unit outward normals."""
        v = self.vertices
        edges = np.roll(v, -1, axis=0) - v
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        return normals, np.einsum("ij,ij->i", normals, v)

    @property
    def area(self) -> float:
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    def minkowski_sum(self, other: ConvexPolygon) -> ConvexPolygon:
        """The set ``{a + b}``: this polygon grown by ``other`` (e.g. an obstacle grown by a centred footprint)."""
        sums = self.vertices[:, None, :] + other.vertices[None, :, :]
        return ConvexPolygon.hull(sums.reshape(-1, 2))

    def signed_distance_bound(self, points: np.ndarray) -> np.ndarray:
        """max_i (a_i p - b_i) for points (n, 2): > 0 outside, <= 0 inside (the depth inside is exact)."""
        A, b = self.halfplanes
        return (np.asarray(points, dtype=float).reshape(-1, 2) @ A.T - b).max(axis=1)

    def contains(self, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """(n,) bool: points (n, 2) inside or on the boundary (grown by ``tol`` [m])."""
        return self.signed_distance_bound(points) <= tol + _TOUCH

    def intersects_segments(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """(n,) bool: whether segments ``p0[i] -> p1[i]`` (n, 2) touch the polygon (closed sets)."""
        A, b = self.halfplanes
        p0 = np.asarray(p0, dtype=float).reshape(-1, 2)
        d = np.asarray(p1, dtype=float).reshape(-1, 2) - p0
        num = b[None, :] + _TOUCH - p0 @ A.T  # need t * den <= num for every half-plane
        den = d @ A.T
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = num / den
        entering = den < -_EPS
        leaving = den > _EPS
        parallel_out = (~entering & ~leaving) & (num < -1e-12)
        t_lo = np.max(np.where(entering, t, 0.0), axis=1, initial=0.0)
        t_hi = np.min(np.where(leaving, t, 1.0), axis=1, initial=1.0)
        return (t_lo <= t_hi) & ~parallel_out.any(axis=1)

    def intersects(self, other: ConvexPolygon, tol: float = 0.0) -> bool:
        """Separating-axis test between two convex polygons; touching counts as intersecting."""
        for poly_a, poly_b in ((self, other), (other, self)):
            A, b = poly_a.halfplanes
            # other's vertices all beyond one of this polygon's edges -> separated
            if np.any((poly_b.vertices @ A.T - b).min(axis=0) > tol + _TOUCH):
                return False
        return True

    def distance(self, other: ConvexPolygon) -> float:
        """Euclidean distance [m] between two convex polygons; 0 when they touch or overlap."""
        if self.intersects(other):
            return 0.0
        return min(_points_to_edges(self.vertices, other.vertices).min(),
                   _points_to_edges(other.vertices, self.vertices).min())

    def __repr__(self) -> str:
        return f"ConvexPolygon({len(self.vertices)} vertices, area={self.area:.4f} m^2)"


def _points_to_edges(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) distance from each point (n, 2) to the closest edge of a closed polygon (k, 2)."""
    a = polygon[None, :, :]
    ab = (np.roll(polygon, -1, axis=0) - polygon)[None, :, :]
    ap = points[:, None, :] - a
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), _EPS), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=2).min(axis=1)


def _edge_normals(v: np.ndarray) -> np.ndarray:
    """Outward normals (..., k, 2) of counter-clockwise polygons (..., k, 2)."""
    e = np.roll(v, -1, axis=-2) - v
    return np.stack([e[..., 1], -e[..., 0]], axis=-1)


def _sat_gaps(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(n, a + b) signed gaps of polygons P (n, a, 2) and Q (b, 2) along every edge normal of both: a positive
    gap separates them; when none is positive, -max(gap) is the penetration depth."""
    n = len(P)
    axes = np.concatenate([_edge_normals(P), np.broadcast_to(_edge_normals(Q), (n,) + Q.shape)], axis=1)
    axes = axes / np.linalg.norm(axes, axis=-1, keepdims=True)
    proj_p = np.einsum("nkd,nad->nka", axes, P)
    proj_q = np.einsum("nkd,bd->nkb", axes, Q)
    return np.maximum(proj_q.min(axis=2) - proj_p.max(axis=2), proj_p.min(axis=2) - proj_q.max(axis=2))


def batch_distances(polygons: np.ndarray, other: np.ndarray) -> np.ndarray:
    """(n,) distance [m] between each convex polygon of ``polygons`` (n, a, 2) and the convex ``other`` (b, 2);
    0 where they touch or overlap. Vertices counter-clockwise."""
    P = np.asarray(polygons, dtype=float)
    Q = np.asarray(other, dtype=float)
    separated = (_sat_gaps(P, Q) > 0).any(axis=1)
    # disjoint convex polygons: the distance is reached at a vertex of one and an edge of the other
    Qn = np.broadcast_to(Q, (len(P),) + Q.shape)
    d = np.minimum(_batch_points_to_edges(P, Qn), _batch_points_to_edges(Qn, P))
    return np.where(separated, d, 0.0)


def batch_penetration(polygons: np.ndarray, other: np.ndarray,
                      bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(n,) penetration depth [m] of each convex polygon (n, a, 2) into the convex ``other`` (b, 2): the least
    translation that separates them, 0 when they are apart. ``bounds``: the polygons' bounding boxes (lower (n, 2),
    upper (n, 2)) when the caller has them (tests against many ``other`` share them)."""
    P = np.asarray(polygons, dtype=float)
    Q = np.asarray(other, dtype=float)
    out = np.zeros(len(P))
    lower, upper = bounds if bounds is not None else (P.min(axis=1), P.max(axis=1))
    # broad phase: polygons whose bounding boxes do not overlap Q's are apart (most of them, in a re-check)
    near = np.all((lower < Q.max(axis=0)) & (upper > Q.min(axis=0)), axis=1)
    if near.any():
        out[near] = np.maximum(0.0, -_sat_gaps(P[near], Q).max(axis=1))
    return out


def _batch_points_to_edges(points: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """(n,) min distance from the points (n, a, 2) to the edges of polygons (n, b, 2)."""
    a = polygons[:, None, :, :]
    ab = (np.roll(polygons, -1, axis=1) - polygons)[:, None, :, :]
    ap = points[:, :, None, :] - a
    t = np.clip(np.sum(ap * ab, axis=3) / np.maximum(np.sum(ab * ab, axis=3), _EPS), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=3).min(axis=(1, 2))
