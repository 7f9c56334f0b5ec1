"""Any situation as ordinary YAML: a scene, an object, the robots and a task, in the folder layout the loaders
resolve names in (``OUT/scenes/``, ``OUT/objects/``, ``OUT/robots/``, ``OUT/tasks/``).

The files hold the situation's own numbers (Python's shortest round-trip form), so the task loads back to the same
content hash; :func:`export_situation` loads it back and checks. Edit them as any hand-written config and use them
with every other command (``cograsp scene show``, ``plan``, ``twin replay``, ``run``).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.errors import CograspError
from cograsp.runtime.scene.situation import Situation


@dataclass(frozen=True)
class ExportedSituation:
    """The files written (the robots file is None when the robots config has no file to copy) and the hash."""

    task: Path
    scene: Path
    object: Path
    robots: Path | None
    content_hash: str


def _flow(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30, sort_keys=False).strip()
    return text[:-3].strip() if text.endswith("\n...") else text  # a scalar's document end marker


def _num(x: float) -> float:
    return float(x) + 0.0  # no -0.0 in the files


def scene_yaml(scene: SceneConfig, robots: str, header: str = "") -> str:
    """The scene as a config file's text (one obstacle or room a line, as the shipped scenes), naming ``robots``."""
    (x0, y0), (x1, y1) = scene.bounds
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"name: {_flow(scene.name)}",
              f"bounds: {_flow([[_num(x0), _num(y0)], [_num(x1), _num(y1)]])}   # [m] min corner, max corner",
              f"resolution: {_flow(_num(scene.resolution))}   # [m] raster cell",
              f"robots: {_flow(robots)}",
              "obstacles:                          # boxes; kind is wall or table"]
    for o in scene.obstacles:
        item = {"name": o.name, "kind": o.kind, "center": [_num(v) for v in o.center],
                "size": [_num(v) for v in o.size], "yaw": _num(o.yaw), "height": _num(o.height)}
        lines.append(f"  - {_flow(item)}")
    lines.append("rooms:" + ("" if scene.rooms else " []"))
    for r in scene.rooms:
        item = {"name": r.name, "center": [_num(v) for v in r.center]}
        if r.occupied:
            item["occupied"] = True
        lines.append(f"  - {_flow(item)}")
    return "\n".join(lines) + "\n"


def object_yaml(obj: ObjectConfig, header: str = "") -> str:
    """The object as a config file's text."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"name: {_flow(obj.name)}",
              f"polygon: {_flow([[_num(x), _num(y)] for x, y in obj.polygon])}   # [m] object frame, counter-clockwise",
              "grasp_points:                       # [m] on the outline"]
    lines += [f"  - {_flow([_num(x), _num(y)])}" for x, y in obj.grasp_points]
    lines += [f"grasp_height: {_flow(_num(obj.grasp_height))}   # [m] carried at",
              f"thickness: {_flow(_num(obj.thickness))}   # [m]"]
    return "\n".join(lines) + "\n"


def task_yaml(situation: Situation, scene_name: str, object_name: str, header: str = "") -> str:
    """The task of ``situation``, naming its scene and object files; a start on a table is written as the table and
    a yaw, a goal room as the room (its centre, any yaw), anything else as poses."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"scene: {_flow(scene_name)}", f"object: {_flow(object_name)}"]
    T = situation.T_world_object_start
    if situation.start_table is not None:
        lines.append(f"start: {_flow({'table': situation.start_table, 'yaw': _num(T.yaw)})}   # [rad]")
    else:
        lines.append(f"start: {_flow({'pose': [_num(T.x), _num(T.y), _num(T.yaw)]})}   # [m, m, rad]")
    room = situation.goal_room
    at_room = room is not None and tuple(situation.scene.room(room).center) == tuple(situation.p_world_goal)
    if at_room and situation.goal_yaw is None:
        lines.append(f"goal: {_flow({'room': room})}   # its centre, any yaw")
    elif at_room:
        lines.append(f"goal: {_flow({'room': room, 'yaw': _num(situation.goal_yaw)})}")
    else:
        gx, gy = situation.p_world_goal
        yaw = None if situation.goal_yaw is None else _num(situation.goal_yaw)
        lines.append(f"goal: {_flow({'pose': [_num(gx), _num(gy), yaw]})}")
    return "\n".join(lines) + "\n"


def export_situation(situation: Situation, out: str | Path, task_name: str, header: str = "",
                     object_note: str = "") -> ExportedSituation:
    """Write ``situation`` under ``out`` as ``tasks/TASK_NAME.yaml``, ``scenes/SCENE.yaml``, ``objects/OBJECT.yaml``
    and a copy of its robots config under ``robots/``, then load the task back.

    Args:
        situation: any situation (a dataset's, a task's).
        out: the folder (created).
        task_name: the task file's stem.
        header: a comment for the top of every file (lines).
        object_note: a further comment for the object file (e.g. its shape and mass).

    Raises:
        CograspError: the written task loads back to another content hash.
    """
    from cograsp.runtime.scene.tasks import load_task

    out = Path(out)
    scene, obj = situation.scene, situation.object
    robots_src = scene.robots.source
    robots_path = None
    if robots_src is not None and Path(robots_src).is_file():
        robots_name = Path(robots_src).stem
        robots_path = out / "robots" / f"{robots_name}.yaml"
        if Path(robots_src).resolve() != robots_path.resolve():
            robots_path.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(robots_src, robots_path)
    else:
        robots_name = scene.robots.name
    scene_path = atomic_write_bytes(out / "scenes" / f"{scene.name}.yaml", scene_yaml(scene, robots_name,
                                                                                      header).encode())
    note = "\n".join(x for x in (header, object_note) if x)
    object_path = atomic_write_bytes(out / "objects" / f"{obj.name}.yaml", object_yaml(obj, note).encode())
    task_path = atomic_write_bytes(out / "tasks" / f"{task_name}.yaml",
                                   task_yaml(situation, scene.name, obj.name, header).encode())
    expected = situation.content_hash()
    got = load_task(task_path).situation.content_hash()
    if got != expected:
        raise CograspError(f"{task_path}: loads back to content hash {got}, the situation's is {expected}")
    return ExportedSituation(task_path, scene_path, object_path, robots_path, expected)
