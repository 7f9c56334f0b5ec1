"""Dataset config: a family of situations (scenes x objects x tables x yaws), paper Sec. IV-A."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from cograsp.runtime.config.objects import ObjectConfig, load_object
from cograsp.runtime.config.reader import Fields, Where, load_yaml
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.config.scenes import SceneConfig, load_scene
from cograsp.runtime.scene.goals import nearest_room_across
from cograsp.runtime.scene.situation import Situation, make_situation, table_start_pose

GOAL_RULES = ("nearest_room_across",)
#: start yaws per table: 360 is one a degree; every yaw is a situation the dataset labels (hours of planning each)
MAX_YAWS = 360
#: scenes, objects or tables one dataset names
MAX_NAMES = 100


@dataclass(frozen=True, eq=False)
class DatasetConfig:
    """Attributes:
        name: dataset name.
        scenes, objects: what is combined.
        tables: table names to start on, or None for every table of each scene.
        yaws: start yaws per table, uniform over [-pi, pi).
        goal: the goal rule (``nearest_room_across``).
    """

    name: str
    scenes: tuple[SceneConfig, ...]
    objects: tuple[ObjectConfig, ...]
    tables: tuple[str, ...] | None
    yaws: int
    goal: str
    source: Path | None = None

    def start_yaws(self) -> list[float]:
        return [-math.pi + 2.0 * math.pi * k / self.yaws for k in range(self.yaws)]

    def __len__(self) -> int:
        n_tables = sum(len(self.tables or [t.name for t in s.tables]) for s in self.scenes)
        return n_tables * len(self.objects) * self.yaws

    def situations(self) -> Iterator[Situation]:
        """Every situation, in a fixed order: scene, object, table, yaw."""
        where = Where(self.source, "")
        for scene in self.scenes:
            tables = self.tables or tuple(t.name for t in scene.tables)
            for obj in self.objects:
                for table in tables:
                    for yaw in self.start_yaws():
                        T_start = table_start_pose(scene, table, yaw, where, "tables")
                        room = nearest_room_across(scene, T_start.translation)
                        if room is None:
                            same = ", ".join(r.name for r in scene.rooms if not r.occupied) or "none"
                            raise where.error(f"scene {scene.name!r}, table {table!r}: no unoccupied room lies across"
                                              f" a passage (same area: {same})", "goal")
                        yield make_situation(scene, obj, T_start, room.center, None, start_table=table,
                                             goal_room=room.name, where=where)


def parse_dataset(data: dict, source: str | Path | None = None) -> DatasetConfig:
    """A dataset from its config mapping; one with a ``family`` key is a drawn family
    (:mod:`cograsp.runtime.procedural.family`), which lists its situations as this one does."""
    if isinstance(data, dict) and "family" in data:
        from cograsp.runtime.procedural.family import parse_family

        return parse_family(data, source)  # type: ignore[return-value]
    f = Fields(data, source)
    f.check_keys(["name", "scenes", "objects", "tables", "yaws", "goal"])
    scenes = tuple(load_scene(resolve_name("scenes", n, f, f"scenes[{i}]")) for i, n in enumerate(_names(f, "scenes")))
    objects = tuple(load_object(resolve_name("objects", n, f, f"objects[{i}]"))
                    for i, n in enumerate(_names(f, "objects")))
    tables_raw = f.raw("tables")
    if tables_raw == "all":
        tables = None
    else:
        tables = tuple(_names(f, "tables"))
        for scene in scenes:
            known = [t.name for t in scene.tables]
            for i, t in enumerate(tables):
                if t not in known:
                    raise f.error(f"unknown table {t!r} in scene {scene.name!r} (tables: {', '.join(known)}, or all)",
                                  f"tables[{i}]")
    return DatasetConfig(
        name=f.string("name"),
        scenes=scenes,
        objects=objects,
        tables=tables,
        yaws=f.integer("yaws", minimum=1, maximum=MAX_YAWS, why="start yaws per table, each a situation"),
        goal=f.string("goal", choices=GOAL_RULES),
        source=Path(source) if source else None,
    )


def _names(f: Fields, key: str) -> list[str]:
    value = f.raw(key)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise f.error("expected a non-empty list of names" + (" or 'all'" if key == "tables" else ""), key)
    if len(value) > MAX_NAMES:
        raise f.error(f"at most {MAX_NAMES} names, got {len(value)}", key)
    return value


def load_dataset(path: str | Path) -> DatasetConfig:
    return parse_dataset(load_yaml(path), path)
