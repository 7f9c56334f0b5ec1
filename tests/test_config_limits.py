"""What the config loaders refuse because it would switch safety off or hurt the process; each refusal is a
ConfigError naming the file and the field."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.reader import load_yaml
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.mission.config import load_mission

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
MAX_FILE_BYTES = 1 << 20  # [bytes] the largest config file read (cograsp.runtime.config.reader.MAX_FILE_BYTES)


def _write(tmp_path: Path, kind: str, data, name: str = "c") -> Path:
    path = tmp_path / kind / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _edited(tmp_path: Path, rel: str, change) -> Path:
    data = yaml.safe_load((CONFIGS / rel).read_text())
    change(data)
    return _write(tmp_path, rel.split("/")[0], data)


def _refused(load, path: Path, field: str, message: str = "") -> str:
    with pytest.raises(ConfigError) as info:
        load(path)
    text = str(info.value)
    assert text.startswith(f"{path}: {field}: "), text
    assert re.search(message, text), text
    return text


# -- the deploy config -----------------------------------------------------------------------------------------------


def test_deploy_refuses_setpoint_timeout_1e9(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["safety"].update(setpoint_timeout=1e9))
    _refused(load_deploy, path, "safety.setpoint_timeout", r"must be within \(0, 0.5\] s|at most 0.5 s")


def test_deploy_refuses_mocap_timeout_1e9(tmp_path):
    path = _edited(tmp_path, "deploy/lab.yaml", lambda d: d["safety"].update(mocap_timeout=1e9))
    _refused(load_deploy, path, "safety.mocap_timeout", r"at most 0.5 s, got 1e\+09 s")


def test_deploy_refuses_a_status_rate_that_never_reports(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d.update(status_rate=1e-6))
    _refused(load_deploy, path, "status_rate", r"within \[1, 200\] Hz")


def test_deploy_refuses_two_robots_on_one_namespace(tmp_path):
    path = _edited(tmp_path, "deploy/lab.yaml", lambda d: d["robots"][1]["base"].update(namespace="dingo1"))
    _refused(load_deploy, path, "robots[1].base.namespace", "'dingo1' is also robots\\[0\\]'s namespace")


def test_deploy_refuses_two_robots_on_one_mocap_body(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["robots"][1]["base"].update(mocap_body="dingo1"))
    _refused(load_deploy, path, "robots[1].base.mocap_body", "both steer on one pose")


def test_deploy_refuses_a_base_on_the_object_body(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["robots"][0]["base"].update(mocap_body="object"))
    _refused(load_deploy, path, "robots[0].base.mocap_body", "the carried object's mocap body")


@pytest.mark.parametrize("name", ["robot1/x", "*", "robot 1", "mocap", "$x"])
def test_deploy_refuses_robot_names_that_are_not_one_key_segment(tmp_path, name):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["robots"][0].update(name=name))
    _refused(load_deploy, path, "robots[0].name", re.escape(repr(name)))


def test_deploy_refuses_mocap_body_names_with_wildcards(tmp_path):
    path = _edited(tmp_path, "deploy/lab.yaml", lambda d: d["mocap"].update(bodies=["dingo1", "dingo2", "**"]))
    _refused(load_deploy, path, "mocap.bodies[2]", "not a mocap body name")


def test_deploy_refuses_an_alias_bomb_under_mocap_options(tmp_path):
    text = (CONFIGS / "deploy/loopback.yaml").read_text()
    levels = ['    l0: &l0 ["lolololololololololololololololololol"]'] + [
        f"    l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, 9)]
    bomb = text.replace("  options:\n", "  options:\n" + "\n".join(levels) + "\n")
    assert len(bomb) - len(text) < 600, "a bomb of a few hundred bytes (9^8 = 43 million strings expanded)"
    path = _write(tmp_path, "deploy", bomb)
    _refused(load_deploy, path, "mocap.options.l5", "once its aliases are expanded")


def test_deploy_refuses_mocap_options_that_are_not_strings(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["mocap"]["options"].update(frequency=[1, 2]))
    _refused(load_deploy, path, "mocap.options.frequency", "expected a string option")


def test_deploy_refuses_nan_in_the_mock_bodies(tmp_path):
    path = _edited(tmp_path, "deploy/loopback.yaml", lambda d: d["mocap"]["options"].update(
        rigid_bodies="dingo1(nan,2.0,0.1,1,0,0,0);dingo2(3.0,2.0,0.1,1,0,0,0)"))
    _refused(load_deploy, path, "mocap.options.rigid_bodies", "body 0 'dingo1\\(nan")


def test_deploy_refuses_a_second_safety_block(tmp_path):
    text = (CONFIGS / "deploy/loopback.yaml").read_text()
    path = _write(tmp_path, "deploy", text + "safety: {setpoint_timeout: 0.4}\n")
    _refused(load_deploy, path, "safety", r"duplicate key 'safety' \(line \d+; first at line \d+\)")


# -- the mission config ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, allowed", [
    ("base_tracking", 1e9, r"at most 0.5 m"),
    ("object_tracking", 1e9, r"at most 0.5 m"),
    ("mocap_timeout", 1e9, r"at most 0.5 s"),
    ("check_rate", 1e-6, r"within \[10, 1000\] Hz"),
])
def test_mission_refuses_a_supervisor_that_never_stops(tmp_path, key, value, allowed):
    path = _edited(tmp_path, "mission/default.yaml", lambda d: d["supervisor"].update({key: value}))
    _refused(load_mission, path, f"supervisor.{key}", allowed)


def test_mission_refuses_a_state_timeout_of_1e9(tmp_path):
    path = _edited(tmp_path, "mission/default.yaml", lambda d: d["timeouts"].update(transport=1e9))
    _refused(load_mission, path, "timeouts.transport", "at most 3600 s")


# -- scenes and objects ----------------------------------------------------------------------------------------------


def test_scene_refuses_a_resolution_that_allocates_half_a_terabyte(tmp_path):
    path = _edited(tmp_path, "scenes/lab.yaml", lambda d: d.update(resolution=1e-5))
    _refused(load_scene, path, "resolution", r"at least 0.005 m")
    path = _edited(tmp_path, "scenes/lab.yaml", lambda d: d.update(resolution=0.005, bounds=[[0, 0], [150, 150]]))
    _refused(load_scene, path, "resolution", r"9e\+08 raster cells .* more than 4000000")


def test_object_refuses_10000_grasp_points(tmp_path):
    def many(d):
        t = np.linspace(-0.79, 0.79, 10_000)
        d["grasp_points"] = np.stack([t, np.full_like(t, -0.05)], axis=1).round(6).tolist()  # all on one edge

    path = _edited(tmp_path, "objects/bar.yaml", many)
    _refused(load_object, path, "grasp_points", "at most 64 points, got 10000")


def test_object_refuses_grasp_height_45(tmp_path):
    path = _edited(tmp_path, "objects/lab_bar.yaml", lambda d: d.update(grasp_height=45))
    _refused(load_object, path, "grasp_height", r"at most 1.5 m, got 45 m \(metres")


def test_object_refuses_an_outline_whose_arithmetic_overflows(tmp_path):
    # the edge test's products overflow to inf and NaN, every comparison is false: the crossing went unseen
    path = _edited(tmp_path, "objects/bar.yaml", lambda d: d.update(
        polygon=[[-1e200, -0.05], [0.8, 0.05], [0.8, -0.05], [-0.8, 0.05]]))
    _refused(load_object, path, "polygon[0][0]", r"within \[-5, 5\] m")


def test_object_refuses_an_outline_that_touches_itself(tmp_path):
    # a vertex 1e-9 m from an edge it is not on: a pinched outline the crossing test's tolerance lets through
    pinched = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1e-9], [0.0, 1.0]]
    path = _edited(tmp_path, "objects/rectangle.yaml", lambda d: d.update(
        polygon=pinched, grasp_points=[[0.25, 0.0], [0.75, 0.0]]))
    _refused(load_object, path, "polygon", r"vertex 3 is 1e-06 mm from edge 0")


def test_object_refuses_a_grasp_point_off_the_outline(tmp_path):
    # 3 cm outside the bar's end: no handle there to close on
    k = yaml.safe_load((CONFIGS / "objects/bar.yaml").read_text())["grasp_points"].index([0.8, 0.0])
    path = _edited(tmp_path, "objects/bar.yaml", lambda d: d["grasp_points"].__setitem__(k, [0.83, 0.0]))
    _refused(load_object, path, f"grasp_points[{k}]", r"0.03 m from the polygon boundary \(max 0.01\)")


# -- the YAML itself -------------------------------------------------------------------------------------------------


def test_non_utf8_bytes_are_refused_with_their_place(tmp_path):
    raw = (CONFIGS / "objects/bar.yaml").read_bytes().replace(b"name: bar", b"name: b\xe9r")
    path = _write(tmp_path, "objects", raw)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: byte ") + r"\d+ \(line \d+\) is not UTF-8"):
        load_object(path)


def test_deep_nesting_is_refused_before_recursion_fails(tmp_path):
    path = _write(tmp_path, "objects", "name: bar\npolygon: " + "[" * 50_000 + "]" * 50_000 + "\n")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: nested deeper than 32 levels")):
        load_object(path)


def test_a_recursive_alias_is_refused(tmp_path):
    path = _write(tmp_path, "objects", "name: bar\npolygon: &p [*p]\n")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: polygon[0]: an alias refers to a node that contains")):
        load_object(path)


def test_files_over_the_size_limit_are_refused(tmp_path):
    text = (CONFIGS / "objects/bar.yaml").read_text() + "#" + "x" * MAX_FILE_BYTES + "\n"
    path = _write(tmp_path, "objects", text)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: file is ") + r"\d+ bytes, more than the 1048576"):
        load_object(path)


def test_duplicate_keys_are_refused_in_nested_mappings(tmp_path):
    path = _write(tmp_path, "x", "a:\n  b: 1\n  c: 2\n  b: 3\n")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: a.b: duplicate key 'b' (line 4; first at line 2)")):
        load_yaml(path)


def test_merge_keys_still_override(tmp_path):
    path = _write(tmp_path, "x", "base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n")
    assert load_yaml(path) == {"base": {"x": 1, "y": 2}, "other": {"x": 1, "y": 3}}


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", "1" + "0" * 400])
def test_non_finite_and_overflowing_numbers_are_refused(tmp_path, value):
    text = (CONFIGS / "objects/bar.yaml").read_text().replace("grasp_height: 0.45", f"grasp_height: {value}")
    path = _write(tmp_path, "objects", text)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: grasp_height: must be finite")):
        load_object(path)


@pytest.mark.parametrize("key,value", [("map_features", 10**6), ("map_features", 10**400), ("hidden", 10**400)])
def test_model_refuses_a_layer_of_a_million_features(tmp_path, key, value):
    from cograsp.learning.model.config import load_experiment

    path = _edited(tmp_path, "model/paper.yaml", lambda d: d["model"].update({key: value}))
    shown = "an integer of 401 digits" if value > 10**300 else str(value)
    _refused(load_experiment, path, f"model.{key}", re.escape(f"must be 4 to 4096, got {shown}"))


@pytest.mark.parametrize("key", ["epochs", "batch_size", "seed", "threads"])
def test_model_refuses_counts_beyond_any_run(tmp_path, key):
    from cograsp.learning.model.config import load_experiment

    path = _edited(tmp_path, "model/paper.yaml", lambda d: d["train"].update({key: 10**400}))
    _refused(load_experiment, path, f"train.{key}", "an integer of 401 digits")
