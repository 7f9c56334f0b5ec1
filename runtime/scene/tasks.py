"""Task config: one situation (scene, object, start, goal)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.reader import Fields, load_yaml
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.scene.goals import nearest_room_across
from cograsp.runtime.scene.situation import Situation, make_situation, table_start_pose


@dataclass(frozen=True, eq=False)
class TaskConfig:
    source: Path | None
    situation: Situation


#: [rad] start and goal yaws lie within +-2 pi: a larger value is a yaw in degrees
MAX_YAW = 6.2832
_YAW = {"unit": "rad", "minimum": -MAX_YAW, "maximum": MAX_YAW, "why": "radians, not degrees"}


def parse_task(data: dict, source: str | Path | None = None) -> TaskConfig:
    f = Fields(data, source)
    f.check_keys(["scene", "object", "start", "goal"], ["name"])
    scene = load_scene(resolve_name("scenes", f.string("scene"), f, "scene"))
    obj = load_object(resolve_name("objects", f.string("object"), f, "object"))

    start = f.mapping("start")
    start_table = None
    if start.has("table"):
        start.check_keys(["table", "yaw"])
        start_table = start.string("table")
        T_start = table_start_pose(scene, start_table, start.number("yaw", **_YAW), start, "table")
    elif start.has("pose"):
        start.check_keys(["pose"])
        x, y, yaw = start.vector("pose", 3)
        Fields({"pose": [yaw]}, source, start.path).vector("pose", 1, **_YAW)
        T_start = Pose2(x, y, yaw)
    else:
        raise start.error("needs {table: NAME, yaw: RAD} or {pose: [x, y, yaw]}")

    goal = f.mapping("goal")
    goal_room = None
    goal_yaw: float | None
    if goal.has("room"):
        goal.check_keys(["room"], ["yaw"])
        goal_room = goal.string("room")
        if goal_room == "nearest_across":
            room = nearest_room_across(scene, T_start.translation)
            if room is None:
                raise goal.error("no unoccupied room lies across a passage from the start", "room")
        else:
            try:
                room = scene.room(goal_room)
            except KeyError:
                names = ", ".join(r.name for r in scene.rooms) or "none"
                raise goal.error(f"unknown room {goal_room!r} in scene {scene.name!r} "
                                 f"(rooms: {names}, or nearest_across)", "room") from None
            if room.occupied:
                raise goal.error(f"room {goal_room!r} is marked occupied", "room")
        goal_room = room.name
        p_goal = room.center
        goal_yaw = None if goal.raw("yaw", None) is None else goal.number("yaw", **_YAW)
    elif goal.has("pose"):
        goal.check_keys(["pose"])
        value = goal.raw("pose")
        if isinstance(value, list) and len(value) == 3 and value[2] is None:
            x, y = Fields({"pose": value[:2]}, source, goal.path).vector("pose", 2)  # yaw: null = any yaw
            goal_yaw = None
        else:
            x, y, goal_yaw = goal.vector("pose", 3)
            Fields({"pose": [goal_yaw]}, source, goal.path).vector("pose", 1, **_YAW)
        p_goal = (x, y)
    else:
        raise goal.error("needs {room: NAME} or {pose: [x, y, yaw]} (yaw may be null)")

    situation = make_situation(scene, obj, T_start, p_goal, goal_yaw, start_table=start_table, goal_room=goal_room,
                               where=f)
    return TaskConfig(Path(source) if source else None, situation)


def load_task(path: str | Path) -> TaskConfig:
    return parse_task(load_yaml(path), path)
