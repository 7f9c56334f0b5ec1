"""Scene config: map bounds, box obstacles (walls and tables), rooms (goal places) and the robot team."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from cograsp.runtime.config.reader import Fields, load_yaml
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.config.robots import RobotsConfig, load_robots
from cograsp.runtime.geometry.convex import ConvexPolygon

OBSTACLE_KINDS = ("wall", "table")

#: the bounds :func:`parse_scene` enforces, each with its reason
MAX_COORDINATE = 1000.0   # [m] scene bounds within +-1 km of the origin: a larger value is a unit mistake (mm)
MAX_EXTENT = 200.0        # [m] per side of the map: a lab or a warehouse floor, no more
MIN_RESOLUTION = 0.005    # [m] raster cell: finer than the robots' own positioning is work for nothing
#: the most raster cells (the map's area over the cell's): the planner rasterises the map and every C-space layer
#: at this resolution, about a byte per cell and layer (the lab at 0.05 m: 16,000 cells; at 1e-5 m it would be
#: 4e11, half a terabyte)
MAX_CELLS = 4_000_000
MAX_OBSTACLES = 500       # obstacles: every collision check and region grows with them
MAX_ROOMS = 100
MAX_HEIGHT = 10.0         # [m] of an obstacle: a larger value is a unit mistake (cm)
MAX_YAW = 6.2832          # [rad] a larger yaw is a value in degrees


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
    """A scene from its config mapping; refuses maps the planner could not rasterise (see the bounds above)."""
    f = Fields(data, source)
    f.check_keys(["name", "bounds", "resolution", "robots", "obstacles", "rooms"])
    lo, hi = f.points("bounds", min_count=2, max_count=2, limit=MAX_COORDINATE,
                      why="[[x_min, y_min], [x_max, y_max]] in metres")[:2]
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise f.error(f"max corner {list(hi)} must exceed min corner {list(lo)} in x and y", "bounds")
    if max(hi[0] - lo[0], hi[1] - lo[1]) > MAX_EXTENT:
        raise f.error(f"{hi[0]-lo[0]:g} x {hi[1]-lo[1]:g} m is larger than {MAX_EXTENT:g} m on a side (metres?)",
                      "bounds")
    resolution = f.number("resolution", positive=True, unit="m", minimum=MIN_RESOLUTION,
                          why="the raster cell side in metres")
    if resolution > min(hi[0] - lo[0], hi[1] - lo[1]) / 4:
        raise f.error(f"{resolution:g} m is too coarse for bounds of {hi[0]-lo[0]:g} x {hi[1]-lo[1]:g} m", "resolution")
    cells = (hi[0] - lo[0]) * (hi[1] - lo[1]) / resolution**2
    if cells > MAX_CELLS:
        raise f.error(f"{resolution:g} m makes {cells:.3g} raster cells over {hi[0]-lo[0]:g} x {hi[1]-lo[1]:g} m, more"
                      f" than {MAX_CELLS} (the planner allocates about a byte per cell and C-space layer); use at"
                      f" least {((hi[0] - lo[0]) * (hi[1] - lo[1]) / MAX_CELLS) ** 0.5:.3g} m", "resolution")
    robots = load_robots(resolve_name("robots", f.string("robots"), f, "robots"))

    obstacles: list[Obstacle] = []
    for o in f.items("obstacles", max_count=MAX_OBSTACLES, why="every collision check grows with them"):
        o.check_keys(["name", "kind", "center", "size", "height"], ["yaw"])
        ob = Obstacle(
            name=o.string("name"),
            kind=o.string("kind", choices=OBSTACLE_KINDS),
            center=o.vector("center", 2, unit="m"),  # type: ignore[arg-type]
            size=o.vector("size", 2, positive=True, unit="m", maximum=2 * MAX_EXTENT,
                          why="metres; no larger than the map"),  # type: ignore[arg-type]
            yaw=o.number("yaw", 0.0, unit="rad", minimum=-MAX_YAW, maximum=MAX_YAW, why="radians, not degrees"),
            height=o.number("height", positive=True, unit="m", maximum=MAX_HEIGHT, why="metres, not centimetres"),
        )
        if any(ob.name == prev.name for prev in obstacles):
            raise o.error(f"duplicate obstacle name {ob.name!r}", "name")
        if not (lo[0] <= ob.center[0] <= hi[0] and lo[1] <= ob.center[1] <= hi[1]):
            raise o.error(f"{list(ob.center)} lies outside the scene bounds {[list(lo), list(hi)]}", "center")
        obstacles.append(ob)

    rooms: list[Room] = []
    for r in f.items("rooms", max_count=MAX_ROOMS, why="each is a goal the search looks at"):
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
