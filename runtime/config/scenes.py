"""Scene config: map bounds, box obstacles (walls and tables), rooms (goal places) and the robot team."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from runtime.config.reader import Fields, load_yaml
from runtime.config.resolve import resolve_name
from runtime.config.robots import RobotsConfig, load_robots
from runtime.geometry.convex import ConvexPolygon

OBSTACLE_KINDS = ("wall", "table")


@dataclass(frozen=True)
class Obstacle:
    """A box standing on the floor.

    Attributes:
        name: unique within the scene.
        kind: ``wall`` or ``table``; tables are where objects start.
        center: (x, y) [m] world frame.
        size: (length along its own x, width) [m].
        yaw: [rad].
        height: [m]; the carried object clears obstacles lower than its underside.
    """

    name: str
    kind: str
    center: tuple[float, float]
    size: tuple[float, float]
    yaw: float
    height: float

    @cached_property
    def polygon(self) -> ConvexPolygon:
        """Footprint of the box in the world frame."""
        return ConvexPolygon.box(self.center, self.size, self.yaw)


@dataclass(frozen=True)
class Room:
    """A goal place: the object is carried to ``center``. An ``occupied`` room is never chosen as a goal."""

    name: str
    center: tuple[float, float]
    occupied: bool = False


@dataclass(frozen=True, eq=False)
class SceneConfig:
    name: str
    bounds: tuple[tuple[float, float], tuple[float, float]]
    resolution: float
    robots: RobotsConfig
    obstacles: tuple[Obstacle, ...]
    rooms: tuple[Room, ...]
    source: Path | None = None

    @property
    def lower(self) -> np.ndarray:
        return np.array(self.bounds[0])

    @property
    def upper(self) -> np.ndarray:
        return np.array(self.bounds[1])

    @property
    def tables(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.obstacles if o.kind == "table")

    def obstacle(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(name)

    def room(self, name: str) -> Room:
        for r in self.rooms:
            if r.name == name:
                return r
        raise KeyError(name)

    def obstacles_taller_than(self, height: float) -> tuple[Obstacle, ...]:
        """Obstacles that reach above ``height`` [m]: the ones a carried object or an arm collides with."""
        return tuple(o for o in self.obstacles if o.height > height)


def parse_scene(data: dict, source: str | Path | None = None) -> SceneConfig:
    f = Fields(data, source)
    f.check_keys(["name", "bounds", "resolution", "robots", "obstacles", "rooms"])
    lo, hi = f.points("bounds", min_count=2)[:2]
    if len(f.raw("bounds")) != 2:
        raise f.error("expected [[x_min, y_min], [x_max, y_max]]", "bounds")
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise f.error(f"max corner {list(hi)} must exceed min corner {list(lo)} in x and y", "bounds")
    resolution = f.number("resolution", positive=True, unit="m")
    if resolution > min(hi[0] - lo[0], hi[1] - lo[1]) / 4:
        raise f.error(f"{resolution:g} m is too coarse for bounds of {hi[0]-lo[0]:g} x {hi[1]-lo[1]:g} m", "resolution")
    robots = load_robots(resolve_name("robots", f.string("robots"), f, "robots"))

    obstacles: list[Obstacle] = []
    for o in f.items("obstacles"):
        o.check_keys(["name", "kind", "center", "size", "height"], ["yaw"])
        ob = Obstacle(
            name=o.string("name"),
            kind=o.string("kind", choices=OBSTACLE_KINDS),
            center=o.vector("center", 2, unit="m"),  # type: ignore[arg-type]
            size=o.vector("size", 2, positive=True, unit="m"),  # type: ignore[arg-type]
            yaw=o.number("yaw", 0.0),
            height=o.number("height", positive=True, unit="m"),
        )
        if any(ob.name == prev.name for prev in obstacles):
            raise o.error(f"duplicate obstacle name {ob.name!r}", "name")
        if not (lo[0] <= ob.center[0] <= hi[0] and lo[1] <= ob.center[1] <= hi[1]):
            raise o.error(f"{list(ob.center)} lies outside the scene bounds {[list(lo), list(hi)]}", "center")
        obstacles.append(ob)

    rooms: list[Room] = []
    for r in f.items("rooms"):
        r.check_keys(["name", "center"], ["occupied"])
        room = Room(r.string("name"), r.vector("center", 2, unit="m"), r.boolean("occupied", False))  # type: ignore[arg-type]
        if any(room.name == prev.name for prev in rooms) or any(room.name == ob.name for ob in obstacles):
            raise r.error(f"duplicate name {room.name!r}", "name")
        if not (lo[0] <= room.center[0] <= hi[0] and lo[1] <= room.center[1] <= hi[1]):
            raise r.error(f"{list(room.center)} lies outside the scene bounds", "center")
        for ob in obstacles:
            if ob.polygon.contains(np.array(room.center))[0]:
                raise r.error(f"{list(room.center)} lies inside obstacle {ob.name!r}", "center")
        rooms.append(room)

    return SceneConfig(
        name=f.string("name"),
        bounds=(lo, hi),
        resolution=resolution,
        robots=robots,
        obstacles=tuple(obstacles),
        rooms=tuple(rooms),
        source=Path(source) if source else None,
    )


def load_scene(path: str | Path) -> SceneConfig:
    return parse_scene(load_yaml(path), path)
