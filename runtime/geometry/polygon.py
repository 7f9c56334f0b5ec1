"""Simple (possibly non-convex) polygons: validity, areas, distances and a convex decomposition.

Vertices are (n, 2) arrays [m], counter-clockwise, without repeating the first vertex at the end.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import GeometryError
from cograsp.runtime.geometry.convex import ConvexPolygon

_EPS = 1e-12


def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area [m^2]: positive for counter-clockwise vertices."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a, b, p) -> bool:
    return min(a[0], b[0]) - _EPS <= p[0] <= max(a[0], b[0]) + _EPS and (
        min(a[1], b[1]) - _EPS <= p[1] <= max(a[1], b[1]) + _EPS
    )


def segments_intersect(a, b, c, d) -> bool:
    """Whether closed segments ab and cd share a point."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if ((o1 > _EPS and o2 < -_EPS) or (o1 < -_EPS and o2 > _EPS)) and (
        (o3 > _EPS and o4 < -_EPS) or (o3 < -_EPS and o4 > _EPS)
    ):
        return True
    return (
        (abs(o1) <= _EPS and _on_segment(a, b, c))
        or (abs(o2) <= _EPS and _on_segment(a, b, d))
        or (abs(o3) <= _EPS and _on_segment(c, d, a))
        or (abs(o4) <= _EPS and _on_segment(c, d, b))
    )


def first_self_intersection(vertices: np.ndarray) -> tuple[int, int] | None:
    """The first pair of edges (i, j) that cross or touch, or None if the polygon is simple.

    Edge i runs from vertex i to vertex i + 1; adjacent edges may share only their common vertex.
    """
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        if np.linalg.norm(b - a) <= _EPS:
            return (i, i)
        for j in range(i + 1, n):
            c, d = v[j], v[(j + 1) % n]
            if j == i + 1 or (i == 0 and j == n - 1):
                # adjacent: they share one vertex; they must not fold back onto each other
                shared, other_a, other_b = (b, a, d) if j == i + 1 else (a, b, c)
                if abs(_orient(other_a, shared, other_b)) <= _EPS and np.dot(other_a - shared, other_b - shared) > 0:
                    return (i, j)
                continue
            if segments_intersect(a, b, c, d):
                return (i, j)
    return None


def points_in_polygon(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n,) bool: points (n, 2) strictly inside the polygon (even-odd rule; boundary points are undefined)."""
    v = np.asarray(vertices, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y = p[:, 0:1], p[:, 1:2]
    x0, y0 = v[:, 0][None, :], v[:, 1][None, :]
    x1, y1 = np.roll(v[:, 0], -1)[None, :], np.roll(v[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1


def distance_to_boundary(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n,) distance [m] from points (n, 2) to the nearest edge of the polygon."""
    v = np.asarray(vertices, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = v[None, :, :]
    ab = (np.roll(v, -1, axis=0) - v)[None, :, :]
    ap = p[:, None, :] - a
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), _EPS), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p[:, None, :] - closest, axis=2).min(axis=1)


def is_convex(vertices: np.ndarray) -> bool:
    """Whether a counter-clockwise polygon has no reflex vertex."""
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    return all(_orient(v[i - 1], v[i], v[(i + 1) % n]) >= -1e-12 for i in range(n))


class Triangle(NamedTuple):
    i: int
    j: int
    k: int


def triangulate(vertices: np.ndarray) -> list[Triangle]:
    """Ear-clipping triangulation of a simple counter-clockwise polygon: n - 2 index triples."""
    v = np.asarray(vertices, dtype=float)
    remaining = list(range(len(v)))
    triangles: list[Triangle] = []
    guard = 0
    while len(remaining) > 3:
        guard += 1
        if guard > 10 * len(v) ** 2:
            raise GeometryError("triangulation did not converge: is the polygon simple and counter-clockwise?")
        n = len(remaining)
        for k in range(n):
            ip, ic, inx = remaining[k - 1], remaining[k], remaining[(k + 1) % n]
            a, b, c = v[ip], v[ic], v[inx]
            if _orient(a, b, c) <= _EPS:
                continue  # reflex or degenerate corner: not an ear
            others = [q for q in remaining if q not in (ip, ic, inx)]
            if others and _points_in_triangle(v[others], a, b, c).any():
                continue
            triangles.append(Triangle(ip, ic, inx))
            remaining.pop(k)
            break
        else:
            # only collinear corners left: drop one to make progress
            remaining.pop(next(k for k in range(n) if abs(_orient(v[remaining[k - 1]], v[remaining[k]],
                                                                   v[remaining[(k + 1) % n]])) <= _EPS))
    if len(remaining) == 3 and abs(_orient(*v[remaining])) > _EPS:
        triangles.append(Triangle(*remaining))
    return triangles


def _points_in_triangle(p: np.ndarray, a, b, c) -> np.ndarray:
    """Points inside or on a counter-clockwise triangle."""
    def side(u, w):
        return (w[0] - u[0]) * (p[:, 1] - u[1]) - (w[1] - u[1]) * (p[:, 0] - u[0])

    return (side(a, b) >= -_EPS) & (side(b, c) >= -_EPS) & (side(c, a) >= -_EPS)


def convex_decomposition(vertices: np.ndarray) -> list[ConvexPolygon]:
    """Split a simple counter-clockwise polygon into convex pieces whose union is the polygon.

    A convex polygon comes back whole. Otherwise: ear-clipping triangles, then greedy merging of neighbours
    across shared diagonals while the union stays convex (Hertel-Mehlhorn), which gives at most four times the
    minimal number of pieces; for the T, L and panel shapes here it gives the obvious 2-3 pieces.
    """
    v = np.asarray(vertices, dtype=float)
    if signed_area(v) <= 0:
        raise GeometryError("convex decomposition needs counter-clockwise vertices with positive area")
    if is_convex(v):
        return [ConvexPolygon(v)]
    # Ear clipping's result depends on where it starts; try every start and keep the fewest pieces.
    best: list[np.ndarray] | None = None
    for shift in range(len(v)):
        rolled = np.roll(v, -shift, axis=0)
        pieces = _merge_triangles(rolled, [list(t) for t in triangulate(rolled)])
        if best is None or len(pieces) < len(best):
            best = [rolled[p] for p in pieces]
    return [ConvexPolygon(_drop_collinear(p)) for p in best]


def _merge_triangles(v: np.ndarray, pieces: list[list[int]]) -> list[list[int]]:
    """Greedily merge neighbouring pieces across shared diagonals while the union stays convex."""
    merged = True
    while merged:
        merged = False
        for a in range(len(pieces)):
            for b in range(a + 1, len(pieces)):
                union = _merge_across_edge(pieces[a], pieces[b])
                if union is not None and is_convex(v[union]):
                    pieces[a] = union
                    pieces.pop(b)
                    merged = True
                    break
            if merged:
                break
    return pieces


def _merge_across_edge(p: list[int], q: list[int]) -> list[int] | None:
    """Union of two counter-clockwise index cycles that share exactly one edge, or None."""
    for i in range(len(p)):
        u, w = p[i], p[(i + 1) % len(p)]
        # q traverses the shared edge in the opposite direction: w -> u
        for j in range(len(q)):
            if q[j] == w and q[(j + 1) % len(q)] == u:
                p_rest = p[i + 1:] + p[: i + 1]  # starts at w, ends at u
                q_rest = q[j + 1:] + q[: j + 1]  # starts at u, ends at w
                return p_rest[:-1] + q_rest[:-1]
    return None


def _drop_collinear(v: np.ndarray) -> np.ndarray:
    n = len(v)
    keep = [i for i in range(n) if abs(_orient(v[i - 1], v[i], v[(i + 1) % n])) > 1e-12]
    return v[keep]
