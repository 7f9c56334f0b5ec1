"""The arm targets (runtime/arm/poses.py): frames, the gripper's turn about the handle, heights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cograsp.runtime.arm import poses as ap
from cograsp.runtime.geometry.rotations import matrix_quaternion, quaternion_matrix
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.scene.tasks import load_task

TASK = "configs/tasks/default.yaml"


@pytest.fixture(scope="module")
def situation():
    return load_task(TASK).situation


def test_heights_of_the_default_task(situation):
    h = ap.grasp_heights(situation)
    # table_1 is 0.40 m tall; the bar stands on its 8 cm handles: grasp points 4 cm above the table
    assert h.rest == pytest.approx(0.44)
    assert h.pre_grasp == pytest.approx(0.44 + ap.PRE_GRASP_CLEARANCE)
    assert h.carry == pytest.approx(situation.object.grasp_height)
    # room_a has no table: released at the lowest safe tool height, the bar falls onto its handles on the floor
    assert h.place_surface == "floor"
    assert h.place == pytest.approx(situation.robots.arm_mount[2] + ap.MIN_TOOL_HEIGHT)
    assert h.drop == pytest.approx(h.place - 0.04)


def test_a_goal_on_a_table_is_set_down_on_it(situation):
    from dataclasses import replace

    table_2 = next(o for o in situation.scene.obstacles if o.name == "table_2")
    h = ap.grasp_heights(replace(situation, p_world_goal=table_2.center, goal_room=None))
    assert (h.place_surface, h.place, h.drop) == ("table_2", pytest.approx(table_2.height + 0.04), 0.0)


def test_tool_target_frames_and_orientation():
    # base at (2, 1) turned 90 degrees; grasp 0.5 m ahead of it (world +y) at 0.45 m
    mount = (0.0, 0.0, 0.13)
    t = ap.tool_target(np.array([2.0, 1.0]), math.pi / 2, np.array([2.0, 1.5, 0.45]), mount=mount)
    assert t.p_arm_tool == pytest.approx([0.5, 0.0, 0.32])
    R = t.R_arm_tool
    assert R[:, 0] == pytest.approx([0.0, 0.0, -1.0])  # tool x straight down
    assert abs(R[2, 2]) < 1e-12 and abs(R[2, 1]) < 1e-12  # approach and closing axes horizontal
    assert np.linalg.det(R) == pytest.approx(1.0)
    # the quaternion encodes the same rotation
    assert quaternion_matrix(matrix_quaternion(R)) == pytest.approx(R)


@pytest.mark.parametrize("normal_deg", [180.0, 150.0, 120.0, 100.0, -130.0])
def test_the_palm_stays_off_the_object(normal_deg):
    # grasp 0.55 m out along the arm's x; the object's outward normal at the grasp turned by normal_deg
    p = np.array([0.55, 0.0, 0.32])
    n = np.array([math.cos(math.radians(normal_deg)), math.sin(math.radians(normal_deg))])
    psi = ap.approach_angle(p, n)
    a = np.array([math.cos(psi), math.sin(psi)])
    inward = -n
    angle = math.degrees(math.acos(float(np.clip(a @ inward, -1, 1))))
    wrist = float(np.linalg.norm(p[:2] - ap.WRIST_TO_TOOL * a))
    assert ap.WRIST_BAND[0] - 1e-9 <= wrist <= ap.WRIST_BAND[1] + 1e-9
    reachable_cone = math.degrees(ap._offset_for(0.55, ap.WRIST_BAND[1])) + math.degrees(ap.APPROACH_CONE)
    if abs(180.0 - abs(normal_deg)) <= reachable_cone:  # the arm can keep the palm within the cone
        assert angle <= math.degrees(ap.APPROACH_CONE) + 1e-6
    # radial where the cone allows it: the wrist in line between base and grasp
    if abs(180.0 - abs(normal_deg)) <= math.degrees(ap.APPROACH_CONE):
        assert psi == pytest.approx(0.0, abs=1e-12)


def test_the_approach_turns_continuously_with_the_object():
    p = np.array([0.5, 0.1, 0.32])
    angles = np.radians(np.linspace(100.0, 260.0, 400))
    psi = [ap.approach_angle(p, np.array([math.cos(a), math.sin(a)])) for a in angles]
    assert np.max(np.abs(np.diff(np.unwrap(psi)))) < math.radians(1.0)


def test_outward_normals_of_the_bar(situation):
    n = ap.outward_normals(situation.object)
    gp = situation.object.grasp_points
    expected = {(0.315, 0.0): (1.0, 0.0), (-0.315, 0.0): (-1.0, 0.0), (0.0, -0.03): (0.0, -1.0),
                (0.2, 0.03): (0.0, 1.0)}
    for (x, y), e in expected.items():
        k = int(np.argmin(np.linalg.norm(gp - [x, y], axis=1)))
        assert n[k] == pytest.approx(e)


def test_grasp_targets_put_the_tool_on_the_grasp_points(situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates

    cand = sample_grasp_candidates(situation)
    rows = (42, 116)
    bases = cand.p_world_base[list(rows)]
    grasps = tuple(int(cand.grasp_index[k]) for k in rows)
    T = situation.T_world_object_start
    targets = ap.grasp_targets(situation, Pose2(T.x, T.y, T.yaw), bases, grasps, 0.45)
    for r, t in enumerate(targets):
        # back to the world: base + R(yaw) p_arm + mount
        yaw = situation.robots.base.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        p = t.p_arm_tool
        world = np.array([bases[r][0] + c * p[0] - s * p[1], bases[r][1] + s * p[0] + c * p[1], p[2] + 0.13])
        assert world[:2] == pytest.approx(cand.p_world_grasp[rows[r]], abs=1e-9)
        assert world[2] == pytest.approx(0.45)
        assert ap.WRIST_BAND[0] <= np.hypot(*(p[:2] - ap.WRIST_TO_TOOL * t.R_arm_tool[:2, 2])) <= ap.WRIST_BAND[1]


def test_arm_mount_is_read_from_the_robot_config(tmp_path):
    from cograsp.runtime.config.robots import load_robots
    from cograsp.runtime.errors import ConfigError

    robots = load_robots("configs/robots/dingo_gen3lite.yaml")
    assert robots.arm_mount == (0.0, 0.0, 0.13)
    bad = tmp_path / "robots.yaml"
    bad.write_text(open("configs/robots/dingo_gen3lite.yaml").read().replace("arm_mount: [0.0, 0.0, 0.13]",
                                                                              "arm_mount: [0.0, 0.0, -0.1]"))
    with pytest.raises(ConfigError, match="arm_mount.*must be > 0"):
        load_robots(bad)
