"""The twin's Gen3-lite: PyBullet's link frames against an independent numpy DH product, joint limits, and the reach
of the IK at grasp height against the candidates' 0.35-0.70 m band."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

pybullet = pytest.importorskip("pybullet")

from cograsp.runtime.arm import gen3lite  # noqa: E402
from cograsp.runtime.arm.poses import grasp_tool_rotation  # noqa: E402
from cograsp.runtime.config.robots import DEFAULT_ARM_MOUNT as ARM_MOUNT  # noqa: E402
from cograsp.sim_twin.arm_ik import ArmIk  # noqa: E402
from cograsp.sim_twin.robot_urdf import joint_indices, robot_urdf  # noqa: E402

CHASSIS_TOP = ARM_MOUNT[2]

GRASP_HEIGHT = 0.45  # [m] every shipped object


def _dh_numpy(q):
    """Classical DH, written out from the table here (not through sim_twin.gen3lite's helpers)."""
    T = np.eye(4)
    out = [T]
    for (alpha, a, d, off), qi in zip(gen3lite.DH, q):
        ct, st, ca, sa = math.cos(qi + off), math.sin(qi + off), math.cos(alpha), math.sin(alpha)
        A = np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
        T = T @ A
        out.append(T)
    return out


@pytest.fixture(scope="module")
def robot():
    from pybullet_utils.bullet_client import BulletClient

    p = BulletClient(connection_mode=pybullet.DIRECT)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "r.urdf")
        with open(path, "w") as f:
            f.write(robot_urdf("r", (0.686, 0.517), 0.0, ARM_MOUNT))
        body = p.loadURDF(path, useFixedBase=True)
    yield p, body, joint_indices(p, body)
    p.disconnect()


def _pose(p, body, link):
    s = p.getLinkState(body, link, computeForwardKinematics=True)
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
    T[:3, 3] = s[4]
    return T


def test_link_frames_match_an_independent_dh_computation(robot):
    p, body, idx = robot
    rng = np.random.default_rng(7)
    base_xy = np.array([1.3, -0.4])
    p.resetJointState(body, idx["base_x"], base_xy[0])
    p.resetJointState(body, idx["base_y"], base_xy[1])
    T_world_arm = np.eye(4)
    T_world_arm[:3, 3] = [base_xy[0] + ARM_MOUNT[0], base_xy[1] + ARM_MOUNT[1], CHASSIS_TOP]
    for _ in range(20):
        q = rng.uniform(-gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS)
        for i in range(6):
            p.resetJointState(body, idx[f"joint_{i + 1}"], q[i])
        frames = _dh_numpy(q)
        for i in range(6):
            # link_{i+1} is DH frame i turned by q_{i+1} about its z axis
            Rz = np.eye(4)
            Rz[:2, :2] = [[math.cos(q[i]), -math.sin(q[i])], [math.sin(q[i]), math.cos(q[i])]]
            np.testing.assert_allclose(_pose(p, body, idx[f"link_{i + 1}"]), T_world_arm @ frames[i] @ Rz, atol=1e-6)
        np.testing.assert_allclose(_pose(p, body, idx["tool"]), T_world_arm @ frames[6], atol=1e-6)


def test_urdf_joint_limits_are_the_published_ranges(robot):
    p, body, idx = robot
    for i in range(6):
        info = p.getJointInfo(body, idx[f"joint_{i + 1}"])
        assert info[8] == pytest.approx(-gen3lite.JOINT_LIMITS[i], abs=1e-6)
        assert info[9] == pytest.approx(gen3lite.JOINT_LIMITS[i], abs=1e-6)
    assert math.degrees(gen3lite.JOINT_LIMITS[0]) == pytest.approx(154.1)


def test_straight_up_at_zero_and_the_measured_reach():
    # at q = 0 the Gen3 lite stands straight up: 243.3 + 280 + 245 + 235 mm, 57 mm and 10 mm off the axis
    np.testing.assert_allclose(gen3lite.tool_pose(np.zeros(6))[:3, 3], [0.057, -0.010, 1.0033], atol=1e-9)
    # FACTS.md: the tool frame was measured at most 0.763 m from the shoulder over random configurations
    assert gen3lite.max_reach_from_shoulder() == pytest.approx(0.763, abs=0.003)


@pytest.fixture(scope="module")
def ik():
    solver = ArmIk()
    yield solver
    solver.close()


def _target(r, bearing):
    return np.array([r * math.cos(bearing), r * math.sin(bearing), GRASP_HEIGHT - CHASSIS_TOP])


@pytest.mark.parametrize("r", [0.35, 0.45, 0.55, 0.65, 0.70])
def test_ik_reaches_the_whole_band_at_every_bearing(ik, r):
    for bearing in np.radians(np.arange(-180, 180, 30)):
        target = _target(r, bearing)
        res = ik.solve_grasp(target)
        assert res.ok, (r, math.degrees(bearing), res.position_error, res.angle_error)
        T = gen3lite.tool_pose(res.q)
        assert np.linalg.norm(T[:3, 3] - target) < 0.005
        # approach and closing axes horizontal, fingers close around the vertical grasp element
        assert abs(T[2, 2]) < 0.05 and abs(T[2, 1]) < 0.05
        assert np.all(np.abs(res.q) <= gen3lite.JOINT_LIMITS + 1e-9)


@pytest.mark.parametrize("r", [0.80, 0.85])
def test_ik_beyond_reach_is_reported_not_clamped(ik, r):
    for bearing in np.radians([0.0, 120.0, -150.0]):
        res = ik.solve_grasp(_target(r, bearing))
        assert not res.ok
        assert res.position_error > 0.01  # the best it can do, returned with its miss


def test_tool_rotation_is_a_rotation_with_x_down():
    for p in ([0.5, 0.1, 0.3], [-0.2, -0.4, 0.3], [0.36, 0.0, 0.3]):
        R = grasp_tool_rotation(np.array(p))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 0], [0, 0, -1])


class _CountingIk:
    """An ``ArmIk`` that counts its solves."""

    def __init__(self, ik):
        self.ik, self.solves = ik, 0

    def solve(self, *args):
        self.solves += 1
        return self.ik.solve(*args)

    def iter_cold_answers(self, *args):
        yield from ArmIk.iter_cold_answers(self, *args)  # its solves through this one's

    def seeds_for(self, p):
        return self.ik.seeds_for(p)

    def solve_grasp(self, *args):
        return self.ik.solve_grasp(*args)

    @property
    def random_restarts(self):
        return self.ik.random_restarts


def _arm_at_home(ik):
    """A ``TwinArm`` at the twin's home posture with none of its bus or world, solving through a counting IK."""
    from cograsp.runtime.arm.poses import HOME_TOOL
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.sim_twin.backends.arm import TwinArm

    cfg = load_deploy(Path(__file__).resolve().parents[1] / "configs/deploy/loopback.yaml").robot("robot1").arm
    return TwinArm.detached(cfg, _CountingIk(ik), ik.solve_grasp(np.array(HOME_TOOL)).q)


def _run(arm, goal):
    """(the value of ``arm``'s reach search for ``goal``, the most IK solves in one of its steps, its steps)."""
    search, most, steps = arm._reach_search(goal), 0, 0
    while True:
        before = arm.ik.solves
        try:
            next(search)
        except StopIteration as done:
            return done.value, max(most, arm.ik.solves - before), steps + 1
        most, steps = max(most, arm.ik.solves - before), steps + 1


def test_a_reach_from_the_seed_postures_is_solved_one_ik_solve_per_control_tick(ik):
    from cograsp.runtime.arm.poses import HOME_TOOL

    # 6 cm beside home with the palm turned to +y: the warm start misses, one seed posture reaches
    p_goal = np.array(HOME_TOOL) + [0.0, 0.06, 0.0]
    R_goal = grasp_tool_rotation(p_goal, np.array([0.0, 1.0]))
    arm = _arm_at_home(ik)
    assert not ik.solve(p_goal, R_goal, arm.q_to).ok
    reach, most, steps = _run(arm, (p_goal, R_goal))
    assert most == 1 and steps >= 1 + len(ik.seeds_for(p_goal))  # the real-time loop never waits on all seeds
    # the answer all seeds at once give: of those that reach, the one nearest the joints
    reached = [a for a in ik.cold_answers(p_goal, R_goal) if a.ok]
    nearest = min(reached, key=lambda a: float(np.max(np.abs(a.q - arm.q_to))))
    goal, q_start, q_goal, duration, elapsed = reach
    np.testing.assert_allclose(q_goal, nearest.q)
    np.testing.assert_allclose(q_start, arm.q_to)
    assert duration > 0 and elapsed == 0


def test_a_turn_on_the_spot_onto_another_branch_is_refused_and_said(ik):
    from cograsp.runtime.arm.poses import HOME_TOOL

    # at home with the palm turned outwards: every posture that reaches it is more than 45 degrees away
    p_goal = np.array(HOME_TOOL)
    arm = _arm_at_home(ik)
    reach, most, _ = _run(arm, (p_goal, grasp_tool_rotation(p_goal, np.array([1.0, 0.0]))))
    assert reach is None and most == 1
    assert arm.note.startswith("reach refused: a ") and "deg posture change for 0.0 cm" in arm.note


def test_a_goal_that_continues_a_running_reach_is_not_refused_mid_swing(ik):
    from cograsp.runtime.arm.poses import HOME_TOOL

    # the reach of the test above swings the joints by about 210 degrees; just after it starts, the next goal of
    # the stream is 4.5 cm from the tool: counted from the joints it would be a posture change (and the arm would
    # stop mid-swing), counted from the running reach's answer it is the same reach, a little shorter
    p_goal = np.array(HOME_TOOL) + [0.0, 0.06, 0.0]
    R_goal = grasp_tool_rotation(p_goal, np.array([0.0, 1.0]))
    arm = _arm_at_home(ik)
    arm._plan, _, _ = _run(arm, (p_goal, R_goal))
    assert math.degrees(float(np.max(np.abs(arm._plan[2] - arm.q_to)))) > 180.0
    p_next = np.array(HOME_TOOL) + [0.0, 0.045, 0.0]
    reach, most, _ = _run(arm, (p_next, grasp_tool_rotation(p_next, np.array([0.0, 1.0]))))
    assert reach is not None, arm.note
    assert most == 1 and float(np.max(np.abs(reach[2] - arm._plan[2]))) < math.radians(20.0)
