"""Object config: a rigid planar object, its outline and its grasp points (paper Sec. II-A)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from cograsp.runtime.config.reader import Fields, load_yaml
from cograsp.runtime.geometry.convex import ConvexPolygon
from cograsp.runtime.geometry.polygon import (
    convex_decomposition,
    distance_to_boundary,
    first_self_intersection,
    signed_area,
)

#: [m] a grasp point lies within this distance of the polygon's outline: the handle the gripper closes on stands at
#: the point, so a point off the outline is a grasp on nothing or inside the object (the shipped objects' points lie
#: within 0.6 mm of it)
GRASP_POINT_MAX_OFFSET = 0.01
#: the most outline vertices: the shipped outlines have 3 to 10; the simplicity check and the convex decomposition
#: grow with the square of the count
MAX_VERTICES = 64
#: the most grasp points: every ordered pair of them is a candidate for the ranker and the planner, so the work grows
#: with the square of the count (64 points: 4032 pairs; 10,000 points would never finish)
MAX_GRASP_POINTS = 64
#: [m] an object fits in this square around its frame's origin: both robots carry it, each within its arm's reach
MAX_OBJECT_EXTENT = 5.0
#: [m] no vertex comes closer than this to an edge it does not belong to: a thinner neck or a vertex touching an
#: edge is a self-intersection that floating point would hide
MIN_VERTEX_CLEARANCE = 1e-3
#: [m] the highest grasp height: the arm base sits 0.13 m above the floor and the Gen3-lite reaches 0.76 m; a grasp
#: height in centimetres (45) is caught here
MAX_GRASP_HEIGHT = 1.5
#: [m] the thickest object
MAX_THICKNESS = 0.5


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


#: the handle at every grasp point, which the gripper closes on: a vertical cylinder centred on the object's
#: mid-plane, longer than the object is thick, so the object stands on its handles (the twin models it so). Its
#: length is a compromise, measured in the twin: resting, the grasp point must sit high enough above the table
#: for the gripper to clear it (the wrist flange, 3 cm in radius about the approach axis: 1 cm at 8 cm; a 6 cm
#: handle put it on the table); carried at grasp height, the handles' lower ends clear a table 5 cm below by 1 cm
HANDLE_RADIUS = 0.015  # [m]
HANDLE_LENGTH = 0.08   # [m]


@dataclass(frozen=True, eq=False)
class ObjectConfig:
    """A rigid object carried at a fixed height.

    Attributes:
        name: config name.
        polygon: (n, 2) outline [m] in the object frame, counter-clockwise, simple.
        grasp_points: (g, 2) grasp points [m] in the object frame, on the boundary.
        grasp_height: height of the grasp points above the floor while carried [m].
        thickness: vertical thickness of the object [m]; its underside is ``grasp_height - thickness / 2``.
        source: the file it was read from.
    """

    name: str
    polygon: np.ndarray
    grasp_points: np.ndarray
    grasp_height: float
    thickness: float = 0.04
    source: Path | None = None

    @cached_property
    def convex_pieces(self) -> tuple[ConvexPolygon, ...]:
        """Convex pieces (object frame) whose union is the polygon."""
        return tuple(convex_decomposition(self.polygon))

    @property
    def underside_height(self) -> float:
        """Height of the object's underside while carried [m]: it clears obstacles lower than this."""
        return self.grasp_height - 0.5 * self.thickness

    @property
    def rest_depth(self) -> float:
        """Height [m] of the object frame (and of its grasp points) above a surface it rests on: it stands on its
        handles (``HANDLE_LENGTH``) or on its underside, whichever reaches lower."""
        return 0.5 * max(self.thickness, HANDLE_LENGTH)

    @property
    def area(self) -> float:
        return signed_area(self.polygon)


def _closest_approach(polygon: np.ndarray) -> tuple[float, int, int]:
    """(distance [m], vertex k, edge e) of the vertex nearest to an edge it is not an endpoint of."""
    n = len(polygon)
    a, ab = polygon, np.roll(polygon, -1, axis=0) - polygon
    ap = polygon[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab[None], axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-300)[None], 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab[None], axis=2)
    k = np.arange(n)
    d[k, k] = np.inf              # edge k starts at vertex k
    d[k, (k - 1) % n] = np.inf    # edge k - 1 ends at it
    k, e = np.unravel_index(int(np.argmin(d)), d.shape)
    return float(d[k, e]), int(k), int(e)


def parse_object(data: dict, source: str | Path | None = None) -> ObjectConfig:
    """An object from its config mapping; refuses what the planner or the robots cannot carry out (see the module's
    bounds: vertex and grasp-point counts, extent, outline simplicity, grasp points on the outline, heights)."""
    f = Fields(data, source)
    f.check_keys(["name", "polygon", "grasp_points", "grasp_height"], ["thickness"])
    name = f.string("name")
    extent = f"an object fits in +-{MAX_OBJECT_EXTENT:g} m around its frame"
    polygon = np.array(f.points("polygon", min_count=3, max_count=MAX_VERTICES, limit=MAX_OBJECT_EXTENT,
                                why=f"at most {MAX_VERTICES} vertices; {extent}"))
    crossing = first_self_intersection(polygon)
    if crossing is not None:
        i, j = crossing
        raise f.error(f"polygon is not simple: edge {i} and edge {j} cross or touch", "polygon")
    if len(polygon) > 3:
        gap, k, e = _closest_approach(polygon)
        if gap < MIN_VERTEX_CLEARANCE:
            raise f.error(f"polygon is not simple: vertex {k} is {gap * 1000:.3g} mm from edge {e} (at least "
                          f"{MIN_VERTEX_CLEARANCE * 1000:g} mm)", "polygon")
    area = signed_area(polygon)
    if area <= 0:
        raise f.error(
            f"polygon is clockwise or degenerate (signed area {area:.4f} m^2); list the vertices counter-clockwise",
            "polygon",
        )
    grasp_points = np.array(f.points("grasp_points", min_count=2, max_count=MAX_GRASP_POINTS,
                                     limit=MAX_OBJECT_EXTENT,
                                     why=f"at most {MAX_GRASP_POINTS}: the pairs grow with the square of the count"))
    offsets = distance_to_boundary(polygon, grasp_points)
    for i, d in enumerate(offsets):
        if d > GRASP_POINT_MAX_OFFSET + 1e-9:
            raise f.error(
                f"point is {d:.2f} m from the polygon boundary (max {GRASP_POINT_MAX_OFFSET:.2f})",
                f"grasp_points[{i}]",
            )
    gaps = np.linalg.norm(grasp_points[:, None, :] - grasp_points[None, :, :], axis=2)
    for i in range(len(grasp_points)):
        for j in range(i):
            if gaps[i, j] < 1e-6:
                raise f.error(f"duplicates grasp_points[{j}]", f"grasp_points[{i}]")
    grasp_height = f.number("grasp_height", positive=True, unit="m", maximum=MAX_GRASP_HEIGHT,
                            why="metres above the floor; the arms reach no higher")
    thickness = f.number("thickness", 0.04, positive=True, unit="m", maximum=MAX_THICKNESS,
                         why="metres; a thicker object is no panel the grippers close on")
    if thickness >= 2 * grasp_height:
        raise f.error(f"must be less than twice grasp_height ({2 * grasp_height:g} m), got {thickness:g}", "thickness")
    return ObjectConfig(
        name=name,
        polygon=_frozen(polygon),
        grasp_points=_frozen(grasp_points),
        grasp_height=grasp_height,
        thickness=thickness,
        source=Path(source) if source else None,
    )


def load_object(path: str | Path) -> ObjectConfig:
    return parse_object(load_yaml(path), path)
