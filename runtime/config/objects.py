"""Object config: a rigid planar object, its outline and its grasp points (paper Sec. II-A)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from runtime.config.reader import Fields, load_yaml
from runtime.geometry.convex import ConvexPolygon
from runtime.geometry.polygon import (
    convex_decomposition,
    distance_to_boundary,
    first_self_intersection,
    signed_area,
)

GRASP_POINT_MAX_OFFSET = 0.05  # [m] a grasp point lies within this distance of the polygon boundary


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


def parse_object(data: dict, source: str | Path | None = None) -> ObjectConfig:
    f = Fields(data, source)
    f.check_keys(["name", "polygon", "grasp_points", "grasp_height"], ["thickness"])
    name = f.string("name")
    polygon = np.array(f.points("polygon", min_count=3))
    crossing = first_self_intersection(polygon)
    if crossing is not None:
        i, j = crossing
        raise f.error(f"polygon is not simple: edge {i} and edge {j} cross or touch", "polygon")
    area = signed_area(polygon)
    if area <= 0:
        raise f.error(
            f"polygon is clockwise or degenerate (signed area {area:.4f} m^2); list the vertices counter-clockwise",
            "polygon",
        )
    grasp_points = np.array(f.points("grasp_points", min_count=2))
    offsets = distance_to_boundary(polygon, grasp_points)
    for i, d in enumerate(offsets):
        if d > GRASP_POINT_MAX_OFFSET + 1e-9:
            raise f.error(
                f"point is {d:.2f} m from the polygon boundary (max {GRASP_POINT_MAX_OFFSET:.2f})",
                f"grasp_points[{i}]",
            )
    for i in range(len(grasp_points)):
        for j in range(i):
            if np.linalg.norm(grasp_points[i] - grasp_points[j]) < 1e-6:
                raise f.error(f"duplicates grasp_points[{j}]", f"grasp_points[{i}]")
    grasp_height = f.number("grasp_height", positive=True, unit="m")
    thickness = f.number("thickness", 0.04, positive=True, unit="m")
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
