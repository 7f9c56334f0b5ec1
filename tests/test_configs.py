"""Config loading: the contract keys load, and each kind of bad input gets an error naming file and field."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.robots import load_robots
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.scene.datasets import load_dataset
from cograsp.runtime.scene.tasks import load_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def write(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False) if not isinstance(data, str) else data)
    return path


def edit(root: Path, rel: str, change) -> Path:
    """Load root/rel, apply ``change`` to the mapping, write it back."""
    path = root / rel
    data = yaml.safe_load(path.read_text())
    change(data)
    return write(path, data)


def raises(match: str):
    return pytest.raises(ConfigError, match=match)


# -- the contract ----------------------------------------------------------------------------------------------------

CONTRACT_YAML = {
    "objects/bar.yaml": """
name: bar
polygon: [[-0.8, -0.05], [0.8, -0.05], [0.8, 0.05], [-0.8, 0.05]]
grasp_points: [[0.8, 0.0], [-0.8, 0.0], [0.0, 0.05]]
grasp_height: 0.45
""",
    "robots/dingo_gen3lite.yaml": """
name: dingo_gen3lite
count: 2
base: {footprint: [0.686, 0.517], yaw: 0.0, margin: 0.03, max_speed: 1.3, max_accel: 1.0}
arm: {reach: [0.35, 0.70], sample_radius: 0.55, samples: 60}
""",
    "scenes/lab.yaml": """
name: lab
bounds: [[0.0, 0.0], [8.0, 5.0]]   # [m] min corner, max corner
resolution: 0.05                    # [m] raster cell
robots: dingo_gen3lite
obstacles:                          # boxes; kind is wall or table
  - {name: wall_1, kind: wall, center: [4.15, 1.0], size: [0.5, 2.0], yaw: 0.0, height: 2.0}
  - {name: wall_2, kind: wall, center: [4.15, 3.825], size: [0.5, 2.35], yaw: 0.0, height: 2.0}
  - {name: table_1, kind: table, center: [1.5, 1.2], size: [1.0, 0.6], yaw: 0.0, height: 0.40}
rooms:                              # goal places
  - {name: room_a, center: [6.5, 1.2]}
""",
    "tasks/t.yaml": """
scene: lab
object: bar
start: {table: table_1, yaw: 0.5}   # object centred on the table; or {pose: [x, y, yaw]}
goal: {room: room_a}                # or {pose: [x, y, yaw]}; yaw: null means any yaw
""",
    "datasets/d.yaml": """
name: training
scenes: [lab]
objects: [bar]
tables: all                         # or a list of table names
yaws: 24                            # uniform over [-pi, pi)
goal: nearest_room_across           # centre of the nearest unoccupied room across the passage
""",
}


@pytest.fixture
def contract(tmp_path: Path) -> Path:
    """The issue's contract YAML, verbatim in its keys, in a user folder outside the repository."""
    root = tmp_path / "user"
    for rel, text in CONTRACT_YAML.items():
        write(root / rel, text)
    return root


def test_contract_keys_load_from_sibling_folders(contract: Path):
    task = load_task(contract / "tasks/t.yaml")
    s = task.situation
    assert s.scene.source == contract / "scenes/lab.yaml"  # the sibling folder wins over the project's lab
    assert s.object.source == contract / "objects/bar.yaml"
    assert len(s.object.grasp_points) == 3
    assert s.T_world_object_start == (1.5, 1.2, 0.5)
    assert s.p_world_goal == (6.5, 1.2) and s.goal_yaw is None and s.goal_room == "room_a"
    assert s.robots.base.footprint == (0.686, 0.517) and s.robots.arm.samples == 60
    ds = load_dataset(contract / "datasets/d.yaml")
    situations = list(ds.situations())
    assert len(ds) == len(situations) == 24
    assert situations[0].T_world_object_start.yaw == pytest.approx(-math.pi)
    assert all(x.goal_room == "room_a" for x in situations)


def test_names_fall_back_to_project_configs(tmp_path: Path):
    task = write(tmp_path / "tasks/t.yaml", {"scene": "lab", "object": "lab_bar", "start": {"table": "table_1",
                                                                                          "yaw": 0.0},
                                            "goal": {"room": "room_a"}})
    s = load_task(task).situation
    assert s.scene.source == CONFIGS / "scenes/lab.yaml"
    assert s.object.source == CONFIGS / "objects/lab_bar.yaml"


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*/*.yaml")), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shipped_config_loads(path: Path):
    from cograsp.learning.model.config import load_experiment
    from cograsp.runtime.mission.config import load_mission

    loader = {"objects": load_object, "robots": load_robots, "scenes": load_scene, "tasks": load_task,
              "datasets": load_dataset, "deploy": load_deploy, "model": load_experiment,
              "mission": load_mission}.get(path.parent.name)
    if loader is None:
        pytest.skip(f"{path.parent.name} configs belong to later issues")
    loaded = loader(path)
    if path.parent.name == "datasets":
        assert len(list(loaded.situations())) == len(loaded)


def test_paper_dataset_sizes():
    assert len(load_dataset(CONFIGS / "datasets/training.yaml")) == 576
    assert len(load_dataset(CONFIGS / "datasets/generalisation.yaml")) == 180


def test_configs_are_immutable():
    obj = load_object(CONFIGS / "objects/bar.yaml")
    with pytest.raises(AttributeError):
        obj.grasp_height = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        obj.polygon[0, 0] = 3.0


# -- errors name the file and the field -----------------------------------------------------------------------------


def test_unknown_key(contract: Path):
    path = edit(contract, "objects/bar.yaml", lambda d: d.update(colour="red"))
    with raises(re.escape(f"{path}: colour: unknown key 'colour' (allowed: name, polygon, grasp_points, grasp_height,"
                          " thickness)")):
        load_object(path)


def test_unknown_nested_key(contract: Path):
    path = edit(contract, "robots/dingo_gen3lite.yaml", lambda d: d["base"].update(wheels=4))
    with raises(re.escape(f"{path}: base.wheels: unknown key 'wheels' (allowed: footprint, yaw, margin,")):
        load_robots(path)


def test_missing_key(contract: Path):
    path = edit(contract, "objects/bar.yaml", lambda d: d.pop("grasp_height"))
    with raises(re.escape(f"{path}: grasp_height: missing required key")):
        load_object(path)


def test_wrong_type(contract: Path):
    path = edit(contract, "scenes/lab.yaml", lambda d: d["obstacles"][1].update(height="low"))
    with raises(re.escape(f"{path}: obstacles[1].height: expected a number, got a string")):
        load_scene(path)


def test_wrong_vector_length(contract: Path):
    path = edit(contract, "scenes/lab.yaml", lambda d: d["obstacles"][0].update(center=[1.0, 2.0, 3.0]))
    with raises(re.escape(f"{path}: obstacles[0].center: expected a list of 2 numbers, got a list of length 3")):
        load_scene(path)


@pytest.mark.parametrize("value", [0.0, -0.5])
def test_zero_or_negative_size(contract: Path, value: float):
    path = edit(contract, "scenes/lab.yaml", lambda d: d["obstacles"][0].update(size=[0.5, value]))
    with raises(re.escape(f"{path}: obstacles[0].size[1]: must be positive, got {value:g} m")):
        load_scene(path)


def test_negative_footprint(contract: Path):
    path = edit(contract, "robots/dingo_gen3lite.yaml", lambda d: d["base"].update(footprint=[-0.686, 0.517]))
    with raises(re.escape(f"{path}: base.footprint[0]: must be positive, got -0.686 m")):
        load_robots(path)


def test_kind_choices(contract: Path):
    path = edit(contract, "scenes/lab.yaml", lambda d: d["obstacles"][0].update(kind="door"))
    with raises(re.escape(f"{path}: obstacles[0].kind: 'door' is not allowed (allowed: wall, table)")):
        load_scene(path)


def test_self_intersecting_polygon(contract: Path):
    path = edit(contract, "objects/bar.yaml",
                lambda d: d.update(polygon=[[-0.8, -0.05], [0.8, 0.05], [0.8, -0.05], [-0.8, 0.05]]))
    with raises(re.escape(f"{path}: polygon: polygon is not simple: edge 0 and edge 2 cross or touch")):
        load_object(path)


def test_clockwise_polygon(contract: Path):
    path = edit(contract, "objects/bar.yaml", lambda d: d.update(polygon=d["polygon"][::-1]))
    with raises(re.escape(f"{path}: polygon: polygon is clockwise or degenerate")):
        load_object(path)


def test_grasp_point_off_boundary(contract: Path):
    def move(d):
        d["grasp_points"].append([0.0, 0.055])
        d["grasp_points"].append([0.0, 0.0])

    path = edit(contract, "objects/bar.yaml", move)
    # the first offender: [0, 0.055] is 5 mm outside the long edge, within the limit; [0, 0], the bar's middle, is
    # 0.05 from both long edges: on no outline
    with raises(re.escape(f"{path}: grasp_points[4]: point is 0.05 m from the polygon boundary (max 0.01)")):
        load_object(path)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("object", "sofa", "object: unknown object 'sofa' (available: "),
        ("scene", "garage", "scene: unknown scene 'garage' (available: "),
    ],
)
def test_unknown_names(contract: Path, key: str, value: str, message: str):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update({key: value}))
    with raises(re.escape(f"{path}: {message}")) as info:
        load_task(path)
    assert str(contract / f"{key}s") in str(info.value), "the message names the folders searched"


def test_unknown_robots_name(contract: Path):
    path = edit(contract, "scenes/lab.yaml", lambda d: d.update(robots="quadcopters"))
    with raises(re.escape(f"{path}: robots: unknown robot 'quadcopters' (available: dingo_gen3lite")):
        load_scene(path)


def test_unknown_table(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d["start"].update(table="table_9"))
    with raises(re.escape(f"{path}: start.table: unknown table 'table_9' in scene 'lab' (tables: table_1)")):
        load_task(path)


def test_wall_is_not_a_table(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d["start"].update(table="wall_1"))
    with raises(re.escape(f"{path}: start.table: 'wall_1' is a wall, not a table (tables: table_1)")):
        load_task(path)


def test_unknown_room(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d["goal"].update(room="kitchen"))
    with raises(re.escape(f"{path}: goal.room: unknown room 'kitchen' in scene 'lab' (rooms: room_a, or"
                          " nearest_across)")):
        load_task(path)


def test_unknown_dataset_table(contract: Path):
    path = edit(contract, "datasets/d.yaml", lambda d: d.update(tables=["table_1", "table_7"]))
    with raises(re.escape(f"{path}: tables[1]: unknown table 'table_7' in scene 'lab' (tables: table_1, or all)")):
        load_dataset(path)


def test_start_pose_in_collision(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update(start={"pose": [4.0, 1.0, 0.0]}))
    with raises(re.escape(f"{path}: start: start pose (4.000, 1.000, 0.000) is in collision: object 'bar' hits"
                          " wall_1")):
        load_task(path)


def test_start_pose_outside_bounds(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update(start={"pose": [0.3, 2.0, 0.0]}))
    with raises(re.escape("hits bounds")):
        load_task(path)


def test_goal_pose_in_collision(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update(goal={"pose": [4.15, 1.0, 0.0]}))
    with raises(re.escape(f"{path}: goal: goal (4.150, 1.000) is in collision at yaw 0.000: object 'bar' hits wall_1")):
        load_task(path)


def test_goal_pose_with_free_yaw(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update(goal={"pose": [6.0, 3.0, None]}))
    s = load_task(path).situation
    assert s.p_world_goal == (6.0, 3.0) and s.goal_yaw is None


def test_task_needs_start_form(contract: Path):
    path = edit(contract, "tasks/t.yaml", lambda d: d.update(start={"yaw": 0.1}))
    with raises(re.escape(f"{path}: start: needs {{table: NAME, yaw: RAD}} or {{pose: [x, y, yaw]}}")):
        load_task(path)


def test_sample_radius_outside_reach(contract: Path):
    path = edit(contract, "robots/dingo_gen3lite.yaml", lambda d: d["arm"].update(sample_radius=0.9))
    with raises(re.escape(f"{path}: arm.sample_radius: 0.9 m is outside the reach band [0.35, 0.7] m")):
        load_robots(path)


def test_not_a_mapping(tmp_path: Path):
    path = write(tmp_path / "objects/x.yaml", "- just\n- a list\n")
    with raises(re.escape(f"{path}: expected a mapping of keys, got a list")):
        load_object(path)


def test_missing_file(tmp_path: Path):
    with raises("file not found"):
        load_task(tmp_path / "tasks/none.yaml")


def test_dataset_without_room_across(contract: Path):
    path = edit(contract, "scenes/lab.yaml", lambda d: d["obstacles"].pop(1))  # no wall_2: no passage left
    with raises(re.escape(f"{contract / 'datasets/d.yaml'}: goal: scene 'lab', table 'table_1': no unoccupied room"
                          " lies across a passage (same area: room_a)")):
        list(load_dataset(contract / "datasets/d.yaml").situations())
    assert path.exists()
