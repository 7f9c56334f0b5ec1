"""Procedural rigid objects: bars, plates, L and T shapes, bent bars, stars and n-gons, with grasp points along the
outline.

An outline is drawn by shape, moved so that the object frame sits at its centroid, and scaled down where it is
too large for the family: no vertex farther than ``OBJECT_MAX_RADIUS`` from the frame, a least width (the
narrowest slot it passes at some yaw) no more than ``ObjectRanges.max_least_width`` (the family's narrowest passage
less ``PASSAGE_SLACK``). What is then shorter than ``OBJECT_MIN_EXTENT`` is drawn again. The thickness is drawn so
that the panel (``PANEL_DENSITY``) weighs at most ``OBJECT_MAX_MASS``: what two Gen3-lite arms carry.

Grasp points are spread evenly along the perimeter at a spacing drawn from ``ObjectRanges.grasp_spacing`` (the
shipped objects' 0.17-0.34 m), each kept ``VERTEX_INSET`` from the corners of its edge (a handle on a corner is no
handle). Coordinates are rounded to 1 mm; the mapping goes through :func:`cograsp.runtime.config.objects.parse_object`,
the loader of hand-written objects (outline simple and counter-clockwise, grasp points on it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cograsp.runtime.config.objects import MAX_GRASP_POINTS, ObjectConfig, parse_object
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.geometry.convex import convex_hull
from cograsp.runtime.geometry.polygon import signed_area
from cograsp.runtime.procedural.limits import (
    GRASP_HEIGHT_RANGE,
    GRASP_SPACING_RANGE,
    OBJECT_MAX_MASS,
    OBJECT_MAX_RADIUS,
    OBJECT_MIN_EXTENT,
    PANEL_DENSITY,
)

SHAPES = ("bar", "plate", "l", "t", "bent", "star", "ngon")
MAX_ATTEMPTS = 40
VERTEX_INSET = 0.03      # [m] a grasp point keeps this far from its edge's ends (half the edge, if shorter)
MIN_GRASP_GAP = 0.05     # [m] between two grasp points (a short edge can bring two together)
#: the most grasp points a procedural object gets (the loader allows ``MAX_GRASP_POINTS``; the shipped objects 8-24)
MAX_POINTS = 40


@dataclass(frozen=True)
class ObjectRanges:
    """What an object is drawn from.

    Attributes:
        shapes: the outline kinds drawn from, uniformly (of ``SHAPES``).
        grasp_height: [m] range of the carrying height.
        thickness: [m] range of the panel's thickness (drawn lower where the mass bound asks).
        grasp_spacing: [m] range of the spacing of grasp points along the outline.
        max_least_width: [m] the largest least width (the family's narrowest passage less ``PASSAGE_SLACK``).
    """

    shapes: tuple[str, ...] = SHAPES
    grasp_height: tuple[float, float] = GRASP_HEIGHT_RANGE
    thickness: tuple[float, float] = (0.02, 0.05)
    grasp_spacing: tuple[float, float] = GRASP_SPACING_RANGE
    max_least_width: float = 0.75


@dataclass(frozen=True, eq=False)
class DrawnObject:
    """A drawn object: the config, its shape kind, its mass [kg], the mapping it was parsed from, the attempt."""

    object: ObjectConfig
    shape: str
    mass: float
    data: dict
    attempt: int


def _rect(length: float, width: float) -> np.ndarray:
    return np.array([[0.0, 0.0], [length, 0.0], [length, width], [0.0, width]])


def _bar(rng: np.random.Generator) -> np.ndarray:
    return _rect(rng.uniform(0.6, 1.7), rng.uniform(0.05, 0.15))


def _plate(rng: np.random.Generator) -> np.ndarray:
    a, b = rng.uniform(0.6, 1.3), rng.uniform(0.3, 0.8)
    return _rect(max(a, b), min(a, b))


def _l(rng: np.random.Generator) -> np.ndarray:
    a, b = rng.uniform(0.6, 1.3), rng.uniform(0.4, 1.0)
    wa, wb = min(rng.uniform(0.15, 0.4), b - 0.1), min(rng.uniform(0.15, 0.4), a - 0.1)
    return np.array([[0.0, 0.0], [a, 0.0], [a, wa], [wb, wa], [wb, b], [0.0, b]])


def _t(rng: np.random.Generator) -> np.ndarray:
    a, wt = rng.uniform(0.7, 1.3), rng.uniform(0.15, 0.35)
    s, ws = rng.uniform(0.25, 0.7), rng.uniform(0.15, 0.35)
    x0 = float(np.clip((a - ws) / 2 * (1 + rng.uniform(-0.6, 0.6)), 0.05, a - ws - 0.05))
    return np.array([[x0, 0.0], [x0 + ws, 0.0], [x0 + ws, s], [a, s], [a, s + wt], [0.0, s + wt], [0.0, s], [x0, s]])


def _bent(rng: np.random.Generator) -> np.ndarray:
    """A bar bent once: two straight arms, mitred at the bend."""
    l1, l2, w = rng.uniform(0.35, 0.9), rng.uniform(0.35, 0.9), rng.uniform(0.08, 0.3)
    th = math.radians(rng.uniform(20.0, 80.0))
    h = 0.5 * w
    p0, p1 = np.zeros(2), np.array([l1, 0.0])
    p2 = p1 + l2 * np.array([math.cos(th), math.sin(th)])
    n1, n2 = np.array([0.0, 1.0]), np.array([-math.sin(th), math.cos(th)])
    mitre = h * (n1 + n2) / (1.0 + math.cos(th))
    outline = np.array([p0 - h * n1, p1 - mitre, p2 - h * n2, p2 + h * n2, p1 + mitre, p0 + h * n1])
    if rng.random() < 0.5:  # bent the other way: mirror and keep it counter-clockwise
        outline = outline[::-1] * np.array([1.0, -1.0])
    return outline


def _radial(rng: np.random.Generator, angles: np.ndarray, radii: np.ndarray) -> np.ndarray:
    turn = rng.uniform(0.0, 2 * math.pi)
    return np.stack([radii * np.cos(angles + turn), radii * np.sin(angles + turn)], axis=1)


def _star(rng: np.random.Generator) -> np.ndarray:
    k = int(rng.integers(4, 7))
    outer, ratio = rng.uniform(0.35, 0.6), rng.uniform(0.45, 0.75)
    angles = np.arange(2 * k) * math.pi / k
    radii = np.where(np.arange(2 * k) % 2 == 0, outer, outer * ratio) * rng.uniform(0.92, 1.08, 2 * k)
    return _radial(rng, angles, radii)


def _ngon(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 9))
    step = 2 * math.pi / n
    angles = np.arange(n) * step + rng.uniform(-0.2, 0.2, n) * step
    return _radial(rng, angles, rng.uniform(0.35, 0.6) * rng.uniform(0.88, 1.12, n))


BUILDERS: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "bar": _bar, "plate": _plate, "l": _l, "t": _t, "bent": _bent, "star": _star, "ngon": _ngon}


def polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """(2,) area centroid [m] of a simple polygon (n, 2)."""
    v, w = polygon, np.roll(polygon, -1, axis=0)
    cross = v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]
    return np.sum((v + w) * cross[:, None], axis=0) / (3.0 * np.sum(cross))


def widths(polygon: np.ndarray) -> tuple[float, float]:
    """(least width, extent) [m] of an outline (n, 2): the narrowest slot it passes through at some yaw (the least
    distance between two parallel lines enclosing it) and its largest vertex-to-vertex distance."""
    hull = convex_hull(polygon)
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
    proj = normals @ hull.T                              # (edges, vertices)
    least = float(np.min(proj.max(axis=1) - proj.min(axis=1)))
    extent = float(np.max(np.linalg.norm(hull[:, None, :] - hull[None, :, :], axis=2)))
    return least, extent


def grasp_points_along(polygon: np.ndarray, spacing: float, phase: float) -> np.ndarray:
    """(g, 2) grasp points [m] spread evenly along the outline (n, 2) at about ``spacing`` [m], starting
    ``phase`` (in [0, 1)) of a spacing past vertex 0, each kept ``VERTEX_INSET`` from its edge's ends, rounded to
    1 mm, none within ``MIN_GRASP_GAP`` of another."""
    v = np.asarray(polygon, dtype=float)
    ab = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(ab, axis=1)
    ends = np.cumsum(lengths)
    perimeter = float(ends[-1])
    n = int(np.clip(round(perimeter / spacing), 4, MAX_POINTS))
    s = (phase + np.arange(n)) * perimeter / n
    edge = np.minimum(np.searchsorted(ends, s, side="right"), len(v) - 1)
    u = s - (ends[edge] - lengths[edge])
    inset = np.minimum(VERTEX_INSET, 0.5 * lengths[edge])
    u = np.clip(u, inset, lengths[edge] - inset)
    points = np.round(v[edge] + (u / lengths[edge])[:, None] * ab[edge], 3)
    kept: list[np.ndarray] = []
    for p in points:
        if all(np.linalg.norm(p - q) >= MIN_GRASP_GAP for q in kept):
            kept.append(p)
    return np.array(kept)


def object_mass(obj: ObjectConfig) -> float:
    """[kg] of the object as a panel of ``PANEL_DENSITY``."""
    return PANEL_DENSITY * obj.area * obj.thickness


def _outline(rng: np.random.Generator, shape: str, r: ObjectRanges) -> np.ndarray | None:
    raw = BUILDERS[shape](rng)
    if signed_area(raw) < 0:
        raw = raw[::-1]
    raw = raw - polygon_centroid(raw)
    least, _ = widths(raw)
    radius = float(np.max(np.linalg.norm(raw, axis=1)))
    scale = min(1.0, OBJECT_MAX_RADIUS / radius, r.max_least_width / least)
    outline = np.round(raw * scale * (1 - 1e-3 if scale < 1 else 1), 3)  # rounding keeps it inside the bounds
    outline = outline - np.round(polygon_centroid(outline), 3)
    least, extent = widths(outline)
    if (extent < OBJECT_MIN_EXTENT or least > r.max_least_width
            or np.max(np.linalg.norm(outline, axis=1)) > OBJECT_MAX_RADIUS):
        return None
    return np.round(outline, 3) + 0.0


def draw_object(seed: Sequence[int], ranges: ObjectRanges, name: str,
                source: str | Path | None = None) -> DrawnObject:
    """The object of ``seed`` (a sequence of non-negative integers), parsed by the objects' loader.

    Raises:
        ConfigError: no draw in ``MAX_ATTEMPTS`` gave a valid object (naming ``source``): the ranges leave none.
    """
    last = ""
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([*seed, attempt])
        shape = ranges.shapes[int(rng.integers(len(ranges.shapes)))]
        outline = _outline(rng, shape, ranges)
        if outline is None:
            last = f"a {shape} outside the size bounds"
            continue
        area = signed_area(outline)
        thin_enough = OBJECT_MAX_MASS / (PANEL_DENSITY * area)
        hi = min(ranges.thickness[1], thin_enough)
        if hi < ranges.thickness[0]:
            last = f"a {shape} of {area:.2f} m^2 is too heavy at the thinnest panel"
            continue
        thickness = round(float(rng.uniform(ranges.thickness[0], hi)), 3)
        thickness = min(thickness, math.floor(hi * 1000) / 1000)
        grasp_height = round(float(rng.uniform(*ranges.grasp_height)), 2)
        points = grasp_points_along(outline, float(rng.uniform(*ranges.grasp_spacing)), float(rng.random()))
        data = {"name": name, "polygon": outline.tolist(), "grasp_points": points[:MAX_GRASP_POINTS].tolist(),
                "grasp_height": grasp_height, "thickness": thickness}
        try:
            obj = parse_object(data, source)
        except ConfigError as exc:
            last = str(exc)
            continue
        return DrawnObject(obj, shape, object_mass(obj), data, attempt)
    raise ConfigError(source, "object", f"no object {name} in {MAX_ATTEMPTS} draws was valid (last: {last}); widen "
                                        f"the ranges")
