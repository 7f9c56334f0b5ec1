"""The Gen3-lite model of runtime/arm (numpy, no PyBullet) against the twin's PyBullet arm: link frames, the
Jacobian against finite differences, the IK against the twin's IK on its reach cases, the sphere cover of the
links against PyBullet's own distances to the twin's collision shapes."""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pytest

pybullet = pytest.importorskip("pybullet")

from cograsp.runtime.arm import gen3lite, ik  # noqa: E402
from cograsp.runtime.arm.links import SPHERE_SPACING, link_spheres  # noqa: E402
from cograsp.runtime.arm.poses import grasp_tool_rotation, grasp_tool_rotations  # noqa: E402
from cograsp.sim_twin.arm_ik import ArmIk  # noqa: E402
from cograsp.sim_twin.robot_urdf import ARM_LINKS, GRIPPER_LINKS, joint_indices, robot_urdf  # noqa: E402

MOUNT = (0.0, 0.0, 0.3)


@pytest.fixture(scope="module")
def twin_robot():
    from pybullet_utils.bullet_client import BulletClient

    p = BulletClient(connection_mode=pybullet.DIRECT)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "r.urdf")
        with open(path, "w") as f:
            f.write(robot_urdf("r", (0.686, 0.517), 0.0, MOUNT))
        body = p.loadURDF(path, useFixedBase=True)
        probe_shape = p.createCollisionShape(pybullet.GEOM_SPHERE, radius=1e-4)
        probe = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=probe_shape, basePosition=[5, 5, 5])
    yield p, body, joint_indices(p, body), probe
    p.disconnect()


def _set(p, body, idx, q):
    for k, name in enumerate(f"joint_{i}" for i in range(1, 7)):
        p.resetJointState(body, idx[name], float(q[k]))
    for side in ("left", "right"):
        p.resetJointState(body, idx[f"finger_{side}_joint"], 0.015)


def _tool_pose(p, body, link):
    s = p.getLinkState(body, link, computeForwardKinematics=True)
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
    T[:3, 3] = s[4]
    return T


def test_batched_frames_match_pybullet_link_poses_within_a_millimetre(twin_robot):
    p, body, idx, _ = twin_robot
    rng = np.random.default_rng(3)
    q = rng.uniform(-gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS, (40, 6))
    frames = gen3lite.dh_frames_batch(q)
    for k in range(len(q)):
        _set(p, body, idx, q[k])
        for f, T in enumerate(gen3lite.dh_frames(q[k])):
            assert frames[k, f] == pytest.approx(T, abs=1e-12)
        T_tool = _tool_pose(p, body, idx["tool"])
        T_ours = frames[k, -1].copy()
        T_ours[:3, 3] += MOUNT
        assert np.linalg.norm(T_tool[:3, 3] - T_ours[:3, 3]) < 1e-3
        assert ik.angle_between(T_tool[:3, :3], T_ours[:3, :3]) < 1e-3
        for i in range(1, 7):   # link_i's origin is DH frame i-1's
            o = np.array(p.getLinkState(body, idx[f"link_{i}"], computeForwardKinematics=True)[4])
            assert np.linalg.norm(o - (frames[k, i - 1, :3, 3] + MOUNT)) < 1e-3


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    q = rng.uniform(-2.0, 2.0, (6, 6))
    frames = gen3lite.dh_frames_batch(q)
    J = gen3lite.tool_jacobian_batch(frames)
    eps = 1e-6
    for k in range(len(q)):
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            T1, T0 = gen3lite.tool_pose(q[k] + dq), gen3lite.tool_pose(q[k] - dq)
            v = (T1[:3, 3] - T0[:3, 3]) / (2 * eps)
            w = ik.rotation_log(T1[:3, :3] @ T0[:3, :3].T) / (2 * eps)
            assert J[k, :3, i] == pytest.approx(v, abs=1e-6)
            assert J[k, 3:, i] == pytest.approx(w, abs=1e-6)


def test_vectorised_tool_rotation_is_the_mission_rule():
    rng = np.random.default_rng(8)
    p = np.c_[rng.uniform(-0.7, 0.7, (200, 2)), rng.uniform(0.0, 0.3, 200)]
    a = rng.uniform(-np.pi, np.pi, 200)
    n = np.stack([np.cos(a), np.sin(a)], axis=1)
    R = grasp_tool_rotations(p, n)
    for k in range(len(p)):
        assert R[k] == pytest.approx(grasp_tool_rotation(p[k], n[k]), abs=1e-12)


def _reach_cases():
    """The twin's reach cases: grasp points over the band 0.35-0.70 m around the arm at grasp height, normals
    facing the arm and turned off it."""
    cases = []
    for r in (0.36, 0.45, 0.55, 0.65, 0.69):
        for bearing in np.radians(np.arange(-180, 180, 30)):
            for turn in (0.0, 0.8):
                p = np.array([r * math.cos(bearing), r * math.sin(bearing), 0.15])
                out = -np.array([math.cos(bearing + turn), math.sin(bearing + turn)])
                cases.append((p, -out))
    return cases


def test_numpy_ik_reaches_where_the_twins_ik_reaches():
    twin = ArmIk()
    try:
        agree = both = 0
        cases = _reach_cases()
        for p, n_out in cases:
            R = grasp_tool_rotation(p, n_out)
            ours = ik.solve_cold(p, R)
            theirs = twin.solve_grasp(p, None, n_out)
            if ours.ok:   # an answer that claims to reach does reach, by the kinematics
                T = gen3lite.tool_pose(ours.q)
                assert np.linalg.norm(T[:3, 3] - p) <= ik.POSITION_TOL
                assert np.all(np.abs(ours.q) <= gen3lite.JOINT_LIMITS + 1e-12)
            agree += ours.ok == theirs.ok
            both += ours.ok and theirs.ok
        assert agree >= 0.95 * len(cases), f"{agree} of {len(cases)} verdicts agree"
        assert both >= 0.8 * len(cases)
    finally:
        twin.close()


def test_tracking_follows_one_branch_and_reports_a_target_out_of_reach():
    t = np.linspace(0.0, 1.0, 60)
    bearing = 0.3 + 1.2 * t
    p = np.stack([0.5 * np.cos(bearing), 0.5 * np.sin(bearing), np.full_like(t, 0.15)], axis=1)
    n_out = -np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
    R = grasp_tool_rotations(p, n_out)
    start = ik.solve_cold(p[0], R[0])
    tr = ik.track(p, R, start.q)
    assert tr.ok.all()
    assert np.abs(np.diff(tr.q, axis=0)).max() < ik.TRACK_JUMP
    far = p.copy()
    far[40:, :2] *= 0.95 / 0.5   # out of reach from sample 40 on
    tr = ik.track(far, R, start.q, stop_at_failure=True)
    assert tr.ok[:40].all() and not tr.ok[40:].any()


def test_link_spheres_are_as_near_to_a_point_as_the_twins_shapes(twin_robot):
    """Our distance from a point to the arm (min over spheres of |p - c| - r) against PyBullet's distance to the
    twin's cylinders and boxes: never farther than the spheres' documented shortfall, and at most 2.5 cm nearer."""
    p, body, idx, probe = twin_robot
    rng = np.random.default_rng(11)
    q = rng.uniform(-gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS, (12, 6))
    centres, radii = link_spheres(gen3lite.dh_frames_batch(q))
    links = [idx[name] for name in ARM_LINKS + GRIPPER_LINKS if name != "tool"]
    shortfall = max(radii) * (1 - math.sqrt(1 - (SPHERE_SPACING / 2) ** 2)) + 2e-3
    checked = 0
    for k in range(len(q)):
        _set(p, body, idx, q[k])
        for _ in range(25):
            c = centres[k, rng.integers(len(radii))] + np.asarray(MOUNT)
            point = c + rng.normal(size=3) * 0.06
            p.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
            d_twin = min((cp[8] for cp in p.getClosestPoints(body, probe, 0.3)
                          if cp[3] in links), default=None)
            if d_twin is None:
                continue
            d_ours = float((np.linalg.norm(centres[k] + MOUNT - point, axis=1) - radii).min())
            if d_twin <= 0.0:
                assert d_ours <= shortfall
            else:
                assert d_ours <= d_twin + shortfall, (k, point, d_ours, d_twin)
                assert d_ours >= d_twin - 0.025, (k, point, d_ours, d_twin)
            checked += 1
    assert checked > 200
