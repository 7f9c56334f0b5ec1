"""Inverse kinematics of the Gen3-lite for a grasp at the fixed grasp height, by PyBullet IK on a private arm model.

The grasp element is a vertical cylinder, so the gripper may turn about it: the tool's approach axis (z) and its
closing axis (y) are horizontal, its x axis points down, and its yaw is ours to choose
(``runtime.mission.arm_poses.grasp_tool_rotation``, the one definition the mission sends too). Every solution is
checked with the numpy forward kinematics: a target the arm cannot reach comes back with its residual, never
clamped silently.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from runtime.mission.arm_poses import grasp_tool_rotation, matrix_quaternion
from sim_twin import gen3lite
from sim_twin.robot_urdf import arm_urdf

POSITION_TOL = 0.005      # [m] a solution farther than this from its target is "out of reach"
ANGLE_TOL = math.radians(3.0)
#: seed postures (joints 2..5) and whether joint 1 faces the target (False) or away from it (True); found by a
#: search over a grid of postures: together they reach every bearing of the band [0.33, 0.70] m at grasp height
SEEDS = (
    (True, (0.0, 0.0, 0.0, 1.2)),
    (True, (0.8, 0.0, 0.0, 1.2)),
    (False, (-0.8, 1.2, math.pi / 2, -1.2)),
    (False, (-1.5, -2.2, 0.0, -1.2)),
    (True, (0.8, -1.2, math.pi / 2, 1.2)),
)
JOINT1_MARGIN = math.radians(10.0)  # joint 1 kept this far inside its limits over a trajectory, where it can be
OUTER_ITERATIONS = 8  # PyBullet IK calls, each from the previous answer
#: cold starts from seeded random postures when no seed posture gives what is wanted: the five seeds miss handles
#: facing 60-120 degrees away from the arm, which 25-40 % of random starts reach
RANDOM_RESTARTS = 24
RANDOM_SEED = 20261213
#: damped least-squares steps on the numpy kinematics after PyBullet's answer: its null-space IK stalls 1-4 mm off
#: targets well inside the band (measured at 0.36-0.42 m above the arm base), which read as "out of reach"
REFINE_ITERATIONS = 30
REFINE_DAMPING = 1e-3      # [m] Levenberg-Marquardt damping of the weighted 6D error
ANGLE_WEIGHT = 0.1         # [m/rad] one radian of orientation error counts as 10 cm of position error

class IkResult(NamedTuple):
    """Attributes:
        q: (6,) joint angles [rad] within the joint limits.
        position_error: distance [m] of the tool from its target.
        angle_error: angle [rad] between the tool orientation and its target.
    """

    q: np.ndarray
    position_error: float
    angle_error: float

    @property
    def ok(self) -> bool:
        return self.position_error <= POSITION_TOL and self.angle_error <= ANGLE_TOL


def angle_between(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Rotation angle [rad] of ``Ra^T Rb``."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(min(max(c, -1.0), 1.0)))



class ArmIk:
    """PyBullet IK of one Gen3-lite in its own DIRECT client (so the solver never moves the simulated robot)."""

    def __init__(self, random_restarts: int = RANDOM_RESTARTS):
        """``random_restarts``: cold starts from random postures after the seeds miss (``RANDOM_RESTARTS``). The
        live twin passes 0: its real-time loop shares two cores with the runtime, and an unreachable goal cost
        225 ms with them."""
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        self.random_restarts = int(random_restarts)
        self.p = BulletClient(connection_mode=pybullet.DIRECT)
        self._pb = pybullet
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "gen3lite.urdf")
            with open(path, "w") as f:
                f.write(arm_urdf())
            self.body = self.p.loadURDF(path, useFixedBase=True)
        self.tool = self.p.getNumJoints(self.body) - 1
        self.lower = list(-gen3lite.JOINT_LIMITS)
        self.upper = list(gen3lite.JOINT_LIMITS)
        self.ranges = list(2 * gen3lite.JOINT_LIMITS)
        self._joints = list(range(gen3lite.N_JOINTS))
        self._client = self.p._client

    def close(self) -> None:
        if self.p is not None:
            self.p.disconnect()
            self.p = None

    def seeds_for(self, p_arm_grasp: np.ndarray) -> list[np.ndarray]:
        """Seed postures for a grasp at ``p_arm_grasp`` (3,): joint 1 towards or away from its bearing."""
        bearing = math.atan2(p_arm_grasp[1], p_arm_grasp[0])
        out = []
        for away, rest in SEEDS:
            q1 = bearing - math.copysign(math.pi, bearing) if away else bearing
            q1 = float(np.clip(q1, -gen3lite.JOINT_LIMITS[0] + 0.05, gen3lite.JOINT_LIMITS[0] - 0.05))
            out.append(np.array([q1, *rest, 0.0]))
        return out

    def cold_answers(self, p_arm_target: np.ndarray, R_arm_tool: np.ndarray,
                     wanted: Callable[[IkResult], bool] = lambda a: a.ok) -> list[IkResult]:
        """Answers from each of :meth:`seeds_for`, then, while none is ``wanted``, from up to
        ``self.random_restarts`` random postures (the same sequence on every call: deterministic)."""
        return list(self.iter_cold_answers(p_arm_target, R_arm_tool, wanted))

    def iter_cold_answers(self, p_arm_target: np.ndarray, R_arm_tool: np.ndarray,
                          wanted: Callable[[IkResult], bool] = lambda a: a.ok) -> Iterator[IkResult]:
        """:meth:`cold_answers` one solve at a time (a caller in real time spreads them over its ticks)."""
        found = False
        for seed in self.seeds_for(p_arm_target):
            a = self.solve(p_arm_target, R_arm_tool, seed)
            found = found or wanted(a)
            yield a
        if found:
            return
        rng = np.random.default_rng(RANDOM_SEED)
        for _ in range(self.random_restarts):
            a = self.solve(p_arm_target, R_arm_tool, rng.uniform(-gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS))
            yield a
            if wanted(a):
                return

    def solve(self, p_arm_target: np.ndarray, R_arm_tool: np.ndarray, q_seed: np.ndarray) -> IkResult:
        """Joint angles putting the tool at ``p_arm_target`` (3,) [m] with ``R_arm_tool`` (3, 3), from ``q_seed``:
        PyBullet's null-space IK (joint limits, rest pose = the current answer), restarted from its own answer
        until the residual stops shrinking. Joint angles are kept within the limits."""
        q = np.asarray(q_seed, dtype=float)
        target = [float(v) for v in p_arm_target]
        quat = [float(v) for v in matrix_quaternion(R_arm_tool)]
        best: IkResult | None = None
        for _ in range(OUTER_ITERATIONS):
            rest = [float(v) for v in q]
            # the raw module calls: the client wrapper costs more than these calls themselves
            self._pb.resetJointStatesMultiDof(self.body, self._joints, [[v] for v in rest],
                                              physicsClientId=self._client)
            out = self._pb.calculateInverseKinematics(
                self.body, self.tool, target, quat, lowerLimits=self.lower, upperLimits=self.upper,
                jointRanges=self.ranges, restPoses=rest, maxNumIterations=20, residualThreshold=1e-7,
                physicsClientId=self._client)
            q = np.clip(np.array(out[:gen3lite.N_JOINTS]), -gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS)
            T = gen3lite.tool_pose(q)
            res = IkResult(q, float(np.linalg.norm(T[:3, 3] - p_arm_target)), angle_between(T[:3, :3], R_arm_tool))
            improved = best is None or res.position_error + res.angle_error < best.position_error + best.angle_error
            if improved:
                best = res
            if best.position_error < 1e-4 and best.angle_error < 1e-3 or not improved:
                break
        assert best is not None
        if best.position_error >= 1e-4 or best.angle_error >= 1e-3:
            refined = refine(best.q, np.asarray(p_arm_target, dtype=float), R_arm_tool)
            if refined.position_error + refined.angle_error < best.position_error + best.angle_error:
                best = refined
        return best

    def solve_grasp(self, p_arm_grasp: np.ndarray, q_seed: np.ndarray | None = None,
                    n_arm_out: np.ndarray | None = None, turn: tuple[float, float] = (0.0, 0.0)) -> IkResult:
        """IK for a grasp at ``p_arm_grasp`` (3,) [m] (arm base frame) with the tool orientation of
        ``runtime.mission.arm_poses.grasp_tool_rotation`` (``n_arm_out`` (2,): the object's outward normal at the
        grasp, arm frame, or None): from ``q_seed`` when given (warm start along a trajectory), else from each of
        :meth:`cold_answers`, preferring a posture whose joint 1 stays ``JOINT1_MARGIN`` inside its limits while the
        grasp's bearing turns by ``turn`` (min, max) [rad] from here (what is still to come of a trajectory). The
        best answer comes back either way; check ``ok``."""
        p_arm_grasp = np.asarray(p_arm_grasp, dtype=float)
        R = grasp_tool_rotation(p_arm_grasp, n_arm_out)
        if q_seed is not None:
            return self.solve(p_arm_grasp, R, np.asarray(q_seed, dtype=float))
        # cold start: of the postures that reach, those with joint 1 well inside its range (a carry turns the
        # bearing; at the limit the arm would have to swing round), of those the one whose wrist stays highest
        # (an elbow-down posture would sweep the forearm through a table the grasp lies over); else the closest miss
        lim = gen3lite.JOINT_LIMITS[0] - JOINT1_MARGIN

        def is_roomy(a: IkResult) -> bool:
            return a.ok and a.q[0] + turn[0] >= -lim and a.q[0] + turn[1] <= lim

        answers = self.cold_answers(p_arm_grasp, R, is_roomy)
        reached = [a for a in answers if a.ok]
        roomy = [a for a in reached if is_roomy(a)]
        reached = roomy or reached
        if reached:
            return max(reached, key=lambda a: lowest_wrist_point(a.q))
        return min(answers, key=lambda a: a.position_error + a.angle_error)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """(3,) rotation vector [rad] of the rotation matrix ``R`` (3, 3)."""
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(w))
    c = (np.trace(R) - 1.0) / 2.0
    angle = math.atan2(s, c)
    if s < 1e-9:
        if c > 0.0:
            return w
        # half a turn: the axis is the column of R + I of largest norm
        M = R + np.eye(3)
        axis = M[:, int(np.argmax(np.linalg.norm(M, axis=0)))]
        return math.pi * axis / np.linalg.norm(axis)
    return w * (angle / s)


def tool_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``T_base_tool`` (4, 4), geometric Jacobian (6, 6): tool point velocity [m/s] over angular velocity
    [rad/s], arm base frame) at joint angles ``q`` (6,) [rad]: joint i turns about z of DH frame i-1."""
    frames = np.array(gen3lite.dh_frames(q))  # (7, 4, 4)
    T = frames[-1]
    z, o = frames[:-1, :3, 2], frames[:-1, :3, 3]  # (6, 3) each; one np.cross: it costs 30 us a call
    return T, np.vstack([np.cross(z, T[:3, 3] - o).T, z.T])


def refine(q: np.ndarray, p_arm_target: np.ndarray, R_arm_tool: np.ndarray,
           iterations: int = REFINE_ITERATIONS) -> IkResult:
    """Damped least-squares IK on the numpy kinematics from ``q`` (6,), the joints kept within their limits:
    position [m] and orientation (``ANGLE_WEIGHT``) of the tool towards ``p_arm_target`` (3,), ``R_arm_tool``."""
    q = np.asarray(q, dtype=float).copy()
    weight = np.array([1.0, 1.0, 1.0, ANGLE_WEIGHT, ANGLE_WEIGHT, ANGLE_WEIGHT])
    lam2 = REFINE_DAMPING ** 2
    best: IkResult | None = None
    stalled = 0
    for _ in range(iterations + 1):
        T, J = tool_jacobian(q)
        e = np.r_[p_arm_target - T[:3, 3], rotation_log(R_arm_tool @ T[:3, :3].T)]
        res = IkResult(q.copy(), float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])))
        if best is None or res.position_error + res.angle_error < 0.99 * (best.position_error + best.angle_error):
            best, stalled = res, 0
        else:
            stalled += 1  # out of reach or at a joint limit: a few steps that gain nothing end it
        if res.position_error < 1e-5 and res.angle_error < 1e-4 or stalled >= 3:
            break
        Jw = J * weight[:, None]
        dq = Jw.T @ np.linalg.solve(Jw @ Jw.T + lam2 * np.eye(6), e * weight)
        q = np.clip(q + dq, -gen3lite.JOINT_LIMITS, gen3lite.JOINT_LIMITS)
    assert best is not None
    return best


def lowest_wrist_point(q: np.ndarray) -> float:
    """Height [m] above the arm base of the lowest of DH frames 3, 4 and 5 (elbow, forearm end, wrist)."""
    return float(min(T[2, 3] for T in gen3lite.dh_frames(q)[3:6]))
