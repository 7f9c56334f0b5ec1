"""The dataset config ``family: procedural``: a seeded family of drawn scenes and objects.

```yaml
name: procedural
family: procedural
seed: 20261222            # every scene, object, start table and yaw follows from it
scenes: 48                # scenes drawn
objects_per_scene: 2      # objects drawn for each scene
tables: 2                 # start tables per scene (drawn among its tables)
yaws: 3                   # start yaws per table, evenly spaced from a drawn phase
goal: nearest_room_across # the nearest unoccupied room on the goal side of the dividing wall
robots: dingo_gen3lite    # optional (this is the default)
scene: {passage_width: [0.9, 1.6]}   # optional: any range of SceneRanges
object: {shapes: [bar, l, t]}        # optional: any range of ObjectRanges
```

Situations come in a fixed order (scene, object, table, yaw) and situation ``i`` depends only on the seed and
``i``: scene k is drawn from the seed words (seed, 0, k), its object j from (seed, 1, k, j), its start tables from
(seed, 2, k) and the yaw phase of table t from (seed, 3, k, t). Every range is checked against the physical bounds
of :mod:`cograsp.runtime.procedural.limits`; every drawn scene and object goes through the loaders of hand-written ones
and every situation through ``make_situation`` (start and goal free).

"Across" is known from the draw: every room lies on the goal side of the dividing wall, every table on the start
side (the raster rule of ``cograsp.runtime.scene.goals`` closes only openings narrower than 1.2 m, and the family's
passages reach 1.6 m).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.reader import Fields, Where
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.procedural.limits import (
    GRASP_HEIGHT_RANGE,
    PASSAGE_SLACK,
    PASSAGE_WIDTH_LIMITS,
    TABLE_MAX_HEIGHT,
    TABLE_MIN_HEIGHT,
    THICKNESS_RANGE,
)
from cograsp.runtime.procedural.objects import SHAPES, DrawnObject, ObjectRanges, draw_object
from cograsp.runtime.procedural.scenes import DrawnScene, SceneRanges, draw_scene
from cograsp.runtime.scene.situation import Situation, make_situation

FAMILIES = ("procedural",)
GOAL_RULES = ("nearest_room_across",)
MAX_SCENES = 10_000          # every scene is drawn (about 20 ms) when the dataset lists its situations
MAX_OBJECTS_PER_SCENE = 20
MAX_TABLES = 12              # start tables per scene: no more than a scene may have
MAX_YAWS = 360               # as a hand-written dataset: one a degree
MAX_SEED = 2**63 - 1
NAME = re.compile(r"[A-Za-z0-9_-]+")   # the scenes and objects are named after the dataset, and exported as files

#: per range of SceneRanges: (limits, integer, why); a config's range must lie inside its limits
SCENE_LIMITS = {
    "width": ((5.0, 40.0), False, "[m] x extent: room for the tables, the wall and the rooms; a hall at most"),
    "depth": ((3.5, 40.0), False, "[m] y extent: room for a passage and a table's clearance"),
    "passage_width": (PASSAGE_WIDTH_LIMITS, False, "[m] a base with its margin (0.577 m) and 0.2 m to spare; wider"
                                                   " is no passage"),
    "wall_thickness": ((0.05, 1.0), False, "[m] the passage's length"),
    "tables": ((1, MAX_TABLES), True, "tables on the start side"),
    "table_length": ((0.3, 2.0), False, "[m]"),
    "table_width": ((0.3, 1.0), False, "[m]"),
    "table_height": ((TABLE_MIN_HEIGHT, TABLE_MAX_HEIGHT), False,
                     "[m] the arms reach down to it; the handles of a carried object clear it"),
    "rooms": ((1, 6), True, "goal rooms"),
    "obstacles": ((0, 20), True, "pillars, shelves and panels on the goal side"),
}
PROBABILITIES = ("second_passage", "outer_walls")
RESOLUTION_LIMITS = (0.02, 0.1)   # [m] the shipped scenes use 0.05
OBJECT_LIMITS = {
    "grasp_height": (GRASP_HEIGHT_RANGE, "[m] every radius of the arm's reach band reaches it"),
    "thickness": (THICKNESS_RANGE, "[m] the handles stand out of the panel above and below"),
    "grasp_spacing": ((0.1, 0.5), "[m] along the outline (the shipped objects 0.17-0.34)"),
}


@dataclass(frozen=True, eq=False)
class ProceduralDataset:
    """A dataset config of the procedural family; situations as a hand-written dataset's (see the module docstring).

    Attributes:
        name: dataset name.
        seed: the family's seed.
        n_scenes, objects_per_scene, tables, yaws: the counts (tables and yaws per scene and table).
        goal: the goal rule.
        robots: the robots config file.
        scene_ranges, object_ranges: what scenes and objects are drawn from.
        source: the config file.
    """

    name: str
    seed: int
    n_scenes: int
    objects_per_scene: int
    tables: int
    yaws: int
    goal: str
    robots: Path
    scene_ranges: SceneRanges
    object_ranges: ObjectRanges
    source: Path | None = None
    _drawn_scenes: dict = field(default_factory=dict, repr=False, init=False)   # k -> DrawnScene
    _drawn_objects: dict = field(default_factory=dict, repr=False, init=False)  # (k, j) -> DrawnObject

    def __len__(self) -> int:
        return self.n_scenes * self.objects_per_scene * self.tables * self.yaws

    # -- draws -------------------------------------------------------------------------------------------------------
    def drawn_scene(self, k: int) -> DrawnScene:
        """Scene ``k`` (0 <= k < n_scenes), drawn once."""
        if k not in self._drawn_scenes:
            self._drawn_scenes[k] = draw_scene([self.seed, 0, k], self.scene_ranges, str(self.robots),
                                               f"{self.name}_s{k:04d}", self.source)
        return self._drawn_scenes[k]

    def drawn_object(self, k: int, j: int) -> DrawnObject:
        """Object ``j`` of scene ``k``, drawn once."""
        if (k, j) not in self._drawn_objects:
            self._drawn_objects[(k, j)] = draw_object([self.seed, 1, k, j], self.object_ranges,
                                                      f"{self.name}_s{k:04d}_o{j}", self.source)
        return self._drawn_objects[(k, j)]

    @property
    def scenes(self) -> tuple[SceneConfig, ...]:
        """Every scene (each drawn on first use)."""
        return tuple(self.drawn_scene(k).scene for k in range(self.n_scenes))

    @property
    def objects(self) -> tuple[ObjectConfig, ...]:
        """Every object, scene by scene."""
        return tuple(self.drawn_object(k, j).object for k in range(self.n_scenes)
                     for j in range(self.objects_per_scene))

    def start_tables(self, k: int) -> tuple[str, ...]:
        """The start tables of scene ``k``, in the dataset's order."""
        names = self.drawn_scene(k).layout.start_tables
        order = np.random.default_rng([self.seed, 2, k]).permutation(len(names))
        return tuple(names[i] for i in order[:self.tables])

    def start_yaws(self, k: int, t: int) -> list[float]:
        """[rad] the start yaws of start table ``t`` of scene ``k``: ``yaws`` evenly spaced over [-pi, pi) from a
        drawn phase, rounded to 1e-4 rad."""
        phase = float(np.random.default_rng([self.seed, 3, k, t]).uniform(0.0, 2 * math.pi / self.yaws))
        out = []
        for m in range(self.yaws):
            yaw = round(-math.pi + phase + 2 * math.pi * m / self.yaws, 4)
            out.append(yaw - 2 * math.pi if yaw >= math.pi else yaw)
        return [round(y, 4) + 0.0 for y in out]

    def index(self, i: int) -> tuple[int, int, int, int]:
        """(scene, object, table, yaw) indices of situation ``i``."""
        if not 0 <= i < len(self):
            raise IndexError(f"situation {i}: the dataset {self.name} has {len(self)} (0..{len(self) - 1})")
        i, m = divmod(i, self.yaws)
        i, t = divmod(i, self.tables)
        k, j = divmod(i, self.objects_per_scene)
        return k, j, t, m

    def situation(self, i: int) -> Situation:
        """Situation ``i`` of the dataset's order."""
        k, j, t, m = self.index(i)
        drawn = self.drawn_scene(k)
        scene = drawn.scene
        table = self.start_tables(k)[t]
        ob = scene.obstacle(table)
        T_start = Pose2(ob.center[0], ob.center[1], self.start_yaws(k, t)[m])
        room = goal_room(scene, drawn.layout.goal_rooms, np.asarray(ob.center))
        where = Where(self.source, f"situations[{i}]")
        return make_situation(scene, self.drawn_object(k, j).object, T_start, room.center, None, start_table=table,
                              goal_room=room.name, where=where)

    def situations(self) -> Iterator[Situation]:
        """Every situation, in a fixed order: scene, object, table, yaw."""
        for i in range(len(self)):
            yield self.situation(i)


def goal_room(scene: SceneConfig, goal_rooms: tuple[str, ...], p_world_start: np.ndarray):
    """The unoccupied room of ``goal_rooms`` nearest ``p_world_start`` (2,) [m] (straight-line distance)."""
    rooms = [scene.room(n) for n in goal_rooms if not scene.room(n).occupied]
    return min(rooms, key=lambda r: float(np.linalg.norm(np.asarray(r.center) - p_world_start)))


def _range(f: Fields, key: str, default, limits, integer: bool, why: str):
    value = f.raw(key, None)
    if value is None:
        return default
    if not isinstance(value, list) or len(value) != 2:
        raise f.error(f"expected [low, high], got {value!r:.60}", key)
    if integer:
        lo, hi = (Fields({"v": v}, f.source, f.field(key)).integer("v", minimum=int(limits[0]),
                                                                  maximum=int(limits[1]), why=why) for v in value)
    else:
        lo, hi = Fields({key: value}, f.source, f.path).vector(key, 2, minimum=limits[0], maximum=limits[1], why=why)
    if lo > hi:
        raise f.error(f"low {lo:g} exceeds high {hi:g}", key)
    return (lo, hi)


def _scene_ranges(f: Fields) -> SceneRanges:
    keys = [x.name for x in fields(SceneRanges)]
    f.check_keys([], keys)
    base = SceneRanges()
    values = {}
    for key, (limits, integer, why) in SCENE_LIMITS.items():
        values[key] = _range(f, key, getattr(base, key), limits, integer, why)
    for key in PROBABILITIES:
        values[key] = f.number(key, getattr(base, key), minimum=0.0, maximum=1.0, why="a probability")
    values["resolution"] = f.number("resolution", base.resolution, unit="m", minimum=RESOLUTION_LIMITS[0],
                                    maximum=RESOLUTION_LIMITS[1], why="the shipped scenes use 0.05")
    return SceneRanges(**values)


def _object_ranges(f: Fields, passage_width: tuple[float, float]) -> ObjectRanges:
    keys = [x.name for x in fields(ObjectRanges) if x.name != "max_least_width"]
    f.check_keys([], keys)
    base = ObjectRanges()
    values = {key: _range(f, key, getattr(base, key), limits, False, why)
              for key, (limits, why) in OBJECT_LIMITS.items()}
    shapes = f.raw("shapes", None)
    if shapes is None:
        shapes = list(base.shapes)
    if not isinstance(shapes, list) or not shapes or len(shapes) > len(SHAPES):
        raise f.error(f"expected a list of 1 to {len(SHAPES)} shapes of {', '.join(SHAPES)}", "shapes")
    for i, s in enumerate(shapes):
        if s not in SHAPES:
            raise f.error(f"{s!r:.40} is not a shape (allowed: {', '.join(SHAPES)})", f"shapes[{i}]")
        if s in shapes[:i]:
            raise f.error(f"{s!r} is listed twice", f"shapes[{i}]")
    return ObjectRanges(shapes=tuple(shapes), max_least_width=round(passage_width[0] - PASSAGE_SLACK, 3), **values)


def _name(f: Fields) -> str:
    name = f.string("name")
    if not NAME.fullmatch(name) or len(name) > 64:
        raise f.error(f"{name!r:.80} is no file name: letters, digits, '_' and '-', at most 64", "name")
    return name


def parse_family(data: dict, source: str | Path | None = None) -> ProceduralDataset:
    """A procedural dataset config from its mapping (see the module docstring); every count and range bounded."""
    f = Fields(data, source)
    f.check_keys(["name", "family", "seed", "scenes", "objects_per_scene", "tables", "yaws", "goal"],
                 ["robots", "scene", "object"])
    f.string("family", choices=FAMILIES)
    seed = f.integer("seed", minimum=0, maximum=MAX_SEED, why="a non-negative 64-bit integer")
    n_scenes = f.integer("scenes", minimum=1, maximum=MAX_SCENES, why="each is drawn when the situations are listed")
    per_scene = f.integer("objects_per_scene", minimum=1, maximum=MAX_OBJECTS_PER_SCENE,
                          why="objects drawn for each scene")
    scene_ranges = _scene_ranges(f.mapping("scene") if f.has("scene") else Fields({}, source, "scene"))
    tables = f.integer("tables", minimum=1, maximum=MAX_TABLES, why="start tables of each scene")
    if tables > scene_ranges.tables[0]:
        raise f.error(f"{tables} start tables, but a scene may have only {scene_ranges.tables[0]} "
                      f"(scene.tables: {list(scene_ranges.tables)})", "tables")
    object_f = f.mapping("object") if f.has("object") else Fields({}, source, "object")
    object_ranges = _object_ranges(object_f, scene_ranges.passage_width)
    robots = resolve_name("robots", f.string("robots", "dingo_gen3lite"), f, "robots")
    return ProceduralDataset(
        name=_name(f),
        seed=seed,
        n_scenes=n_scenes,
        objects_per_scene=per_scene,
        tables=tables,
        yaws=f.integer("yaws", minimum=1, maximum=MAX_YAWS, why="start yaws per table, each a situation"),
        goal=f.string("goal", choices=GOAL_RULES),
        robots=robots,
        scene_ranges=scene_ranges,
        object_ranges=object_ranges,
        source=Path(source) if source else None,
    )
