"""A situation: one scene layout, one object on its start pose, one goal. One sample of the dataset."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.reader import Where
from cograsp.runtime.config.robots import RobotsConfig
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.scene.world import SceneGeometry, scene_geometry

GOAL_YAW_SAMPLES = 72  # yaws tried when a goal leaves the yaw free, to check that some yaw fits


@dataclass(frozen=True, eq=False)
class Situation:
    """Attributes:
        scene: the scene (map, obstacles, rooms, robots).
        object: the carried object.
        T_world_object_start: the object's start pose.
        p_world_goal: (2,) goal position of the object frame [m].
        goal_yaw: goal yaw [rad], or None when any yaw will do.
        start_table: the table the object starts on, if any.
        goal_room: the room the goal is the centre of, if any.
    """

    scene: SceneConfig
    object: ObjectConfig
    T_world_object_start: Pose2
    p_world_goal: tuple[float, float]
    goal_yaw: float | None
    start_table: str | None = None
    goal_room: str | None = None

    @property
    def robots(self) -> RobotsConfig:
        return self.scene.robots

    @property
    def geometry(self) -> SceneGeometry:
        return scene_geometry(self.scene)

    @property
    def name(self) -> str:
        where = self.start_table or "pose({:.2f},{:.2f})".format(*self.T_world_object_start[:2])
        return f"{self.scene.name}/{self.object.name}/{where}/yaw{self.T_world_object_start.yaw:+.3f}"

    @cached_property
    def p_world_grasp_points(self) -> np.ndarray:
        """(g, 2) grasp points at the start pose, world frame [m]."""
        return self.T_world_object_start.apply(self.object.grasp_points)

    @cached_property
    def object_outline_start(self) -> np.ndarray:
        """(n, 2) object polygon at the start pose, world frame [m]."""
        return self.T_world_object_start.apply(self.object.polygon)

    def content_hash(self) -> str:
        """A stable hash of everything that defines the situation (for caches and dataset shards)."""
        sc = self.scene
        payload = {
            "bounds": sc.bounds, "resolution": sc.resolution,
            "obstacles": [(o.name, o.kind, o.center, o.size, o.yaw, o.height) for o in sc.obstacles],
            "robots": [sc.robots.count, sc.robots.base.__dict__, sc.robots.arm.__dict__],
            "object": [self.object.polygon.tolist(), self.object.grasp_points.tolist(), self.object.grasp_height,
                       self.object.thickness],
            "start": list(self.T_world_object_start), "goal": [self.p_world_goal, self.goal_yaw],
        }
        text = json.dumps(payload, sort_keys=True, default=float)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_situation(
    scene: SceneConfig,
    obj: ObjectConfig,
    T_world_object_start: Pose2,
    p_world_goal: tuple[float, float],
    goal_yaw: float | None,
    *,
    start_table: str | None = None,
    goal_room: str | None = None,
    where: Where | None = None,
) -> Situation:
    """Build a situation and check that its start and goal poses are free; errors name ``where``'s fields."""
    where = where or Where(None, "")
    situation = Situation(scene, obj, T_world_object_start, p_world_goal, goal_yaw, start_table, goal_room)
    geom = situation.geometry
    hits = geom.object_collisions(obj, T_world_object_start)
    if hits:
        raise where.error(
            f"start pose ({T_world_object_start.x:.3f}, {T_world_object_start.y:.3f}, {T_world_object_start.yaw:.3f})"
            f" is in collision: object {obj.name!r} hits {', '.join(hits)}",
            "start",
        )
    yaws = [goal_yaw] if goal_yaw is not None else np.linspace(-math.pi, math.pi, GOAL_YAW_SAMPLES, endpoint=False)
    goal_hits = []
    for y in yaws:  # until a yaw fits: only a goal in collision at every yaw needs them all (for its message)
        goal_hits.append(geom.object_collisions(obj, Pose2(p_world_goal[0], p_world_goal[1], float(y))))
        if not goal_hits[-1]:
            break
    if all(goal_hits):
        at = f"yaw {goal_yaw:.3f}" if goal_yaw is not None else f"every one of {GOAL_YAW_SAMPLES} yaws"
        raise where.error(
            f"goal ({p_world_goal[0]:.3f}, {p_world_goal[1]:.3f}) is in collision at {at}: object {obj.name!r} hits"
            f" {', '.join(sorted(set(sum(goal_hits, []))))}",
            "goal",
        )
    return situation


def table_start_pose(scene: SceneConfig, table: str, yaw: float, where: Where, key: str) -> Pose2:
    """The object centred on ``table`` at world ``yaw``; an error that lists the tables if it is unknown."""
    try:
        ob = scene.obstacle(table)
    except KeyError:
        names = ", ".join(t.name for t in scene.tables) or "none"
        raise where.error(f"unknown table {table!r} in scene {scene.name!r} (tables: {names})", key) from None
    if ob.kind != "table":
        names = ", ".join(t.name for t in scene.tables)
        raise where.error(f"{table!r} is a {ob.kind}, not a table (tables: {names})", key)
    return Pose2(ob.center[0], ob.center[1], float(yaw))


