"""Derived geometry of a scene: obstacle polygons, base configuration-space obstacles, the occupancy raster.

The bases keep a fixed world yaw, so their configuration space is R^2 and a base at ``p`` collides with a
convex obstacle ``O`` exactly when ``p`` lies in ``O (+) B`` (Minkowski sum with the footprint ``B`` grown by the
margin; ``B`` is centred and symmetric, so ``-B = B``).
"""

from __future__ import annotations

import weakref
from functools import cached_property

import numpy as np

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.scenes import Obstacle, SceneConfig
from cograsp.runtime.geometry.convex import ConvexPolygon, batch_penetration
from cograsp.runtime.geometry.raster import OccupancyRaster, rasterize
from cograsp.runtime.geometry.transforms import Pose2, rotate_points


class SceneGeometry:
    """Collision geometry of one scene, computed once and reused by candidates, planner, twin and plots."""

    def __init__(self, scene: SceneConfig):
        self.scene = scene

    @cached_property
    def raster(self) -> OccupancyRaster:
        """Occupancy of every obstacle (walls and tables) at the scene resolution."""
        return rasterize([o.polygon for o in self.scene.obstacles], self.scene.lower, self.scene.upper,
                         self.scene.resolution)

    @cached_property
    def base_clearance(self) -> ConvexPolygon:
        """The base footprint grown by its margin, centred at the origin."""
        return self.scene.robots.base.clearance_polygon()

    @cached_property
    def base_cspace_obstacles(self) -> tuple[ConvexPolygon, ...]:
        """One convex polygon per obstacle: base centres inside it collide (obstacle (+) footprint + margin)."""
        return tuple(o.polygon.minkowski_sum(self.base_clearance) for o in self.scene.obstacles)

    @cached_property
    def base_cspace_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (k, 2), upper (k, 2)) [m]: the bounding box of each of ``base_cspace_obstacles``."""
        boxes = [(c.vertices.min(axis=0), c.vertices.max(axis=0)) for c in self.base_cspace_obstacles]
        return (np.array([lo for lo, _ in boxes]).reshape(-1, 2), np.array([hi for _, hi in boxes]).reshape(-1, 2))

    @cached_property
    def base_center_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (2,), upper (2,)) [m]: a base centre inside keeps its grown footprint inside the map."""
        half = 0.5 * (self.base_clearance.vertices.max(axis=0) - self.base_clearance.vertices.min(axis=0))
        return self.scene.lower + half, self.scene.upper - half

    def base_free(self, p_world_base: np.ndarray) -> np.ndarray:
        """(n,) bool: base centres (n, 2) whose grown footprint is inside the map and clear of every obstacle."""
        p = np.asarray(p_world_base, dtype=float).reshape(-1, 2)
        lo, hi = self.base_center_bounds
        free = np.all((p >= lo) & (p <= hi), axis=1)
        for cobs in self.base_cspace_obstacles:
            free &= ~cobs.contains(p)
        return free

    def tall_obstacles(self, height: float) -> tuple[Obstacle, ...]:
        """Obstacles reaching above ``height`` [m]."""
        return self.scene.obstacles_taller_than(height)

    def object_collisions(self, obj: ObjectConfig, T_world_object: Pose2) -> list[str]:
        """Names of what the carried object at ``T_world_object`` hits: obstacles taller than its underside,
        and ``"bounds"`` if it leaves the map. Empty when the pose is free."""
        pieces = object_pieces_in_world(obj, T_world_object)
        hits: list[str] = []
        outline = T_world_object.apply(obj.polygon)
        if np.any(outline < self.scene.lower) or np.any(outline > self.scene.upper):
            hits.append("bounds")
        for o in self.tall_obstacles(obj.underside_height):
            if any(piece.intersects(o.polygon) for piece in pieces):
                hits.append(o.name)
        return hits


    def object_overlaps(self, obj: ObjectConfig, poses: np.ndarray) -> dict[str, np.ndarray]:
        """Exact overlaps [m] of the carried object at poses (n, 3) = (x, y, yaw): for every obstacle taller than
        its underside, the penetration depth of the deepest convex piece (0 when clear), and under ``"bounds"``
        how far it reaches outside the map."""
        poses = np.atleast_2d(poses)
        out = {"bounds": np.zeros(len(poses))}
        walls = self.tall_obstacles(obj.underside_height)
        for o in walls:
            out[o.name] = np.zeros(len(poses))
        for piece in obj.convex_pieces:
            world = rotate_points(piece.vertices, poses[:, 2]) + poses[:, None, :2]
            box = (world.min(axis=1), world.max(axis=1))
            outside = np.maximum(self.scene.lower - box[0], box[1] - self.scene.upper)
            out["bounds"] = np.maximum(out["bounds"], np.maximum(outside.max(axis=1), 0.0))
            for o in walls:
                out[o.name] = np.maximum(out[o.name], batch_penetration(world, o.polygon.vertices, box))
        return out


def object_pieces_in_world(obj: ObjectConfig, T_world_object: Pose2) -> list[ConvexPolygon]:
    """The object's convex pieces placed at ``T_world_object``."""
    return [ConvexPolygon(T_world_object.apply(p.vertices)) for p in obj.convex_pieces]


_GEOMETRY: weakref.WeakKeyDictionary[SceneConfig, SceneGeometry] = weakref.WeakKeyDictionary()


def scene_geometry(scene: SceneConfig) -> SceneGeometry:
    """The one :class:`SceneGeometry` of ``scene`` (computed on first use, shared by all its situations)."""
    geom = _GEOMETRY.get(scene)
    if geom is None:
        geom = _GEOMETRY[scene] = SceneGeometry(scene)
    return geom
