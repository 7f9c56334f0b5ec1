"""Inverse kinematics of the Gen3-lite for a grasp at the fixed grasp height, by PyBullet IK on a private arm model.

The grasp element is a vertical cylinder, so the gripper may turn about it: the tool's approach axis (z) and its
closing axis (y) are horizontal, its x axis points down, and its yaw is ours to choose
(``cograsp.runtime.arm.poses.grasp_tool_rotation``, the one definition the mission sends too). Every solution is
checked with the numpy forward kinematics: a target the arm cannot reach comes back with its residual, never
clamped silently.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator

import numpy as np

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.arm.ik import (
    ANGLE_TOL,
    POSITION_TOL,
    RANDOM_RESTARTS,
    RANDOM_SEED,
    IkResult,
    angle_between,
    choose,
    is_roomy,
    refine,
    seeds_for,
)
from cograsp.runtime.arm.poses import grasp_tool_rotation
from cograsp.runtime.geometry.rotations import matrix_quaternion
from cograsp.sim_twin.robot_urdf import arm_urdf

__all__ = ["ANGLE_TOL", "POSITION_TOL", "ArmIk", "IkResult"]

OUTER_ITERATIONS = 8  # PyBullet IK calls, each from the previous answer
#: PyBullet's null-space IK stalls 1-4 mm off targets well inside the band (measured at 0.36-0.42 m above the arm
#: base), which would read as "out of reach": its answer is refined by ``cograsp.runtime.arm.ik.refine`` (damped least
#: squares on the numpy kinematics)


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
        """Seed postures for a grasp at ``p_arm_grasp`` (3,) (``cograsp.runtime.arm.ik.seeds_for``)."""
        return seeds_for(p_arm_grasp)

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
        ``cograsp.runtime.arm.poses.grasp_tool_rotation`` (``n_arm_out`` (2,): the object's outward normal at the
        grasp, arm frame, or None): from ``q_seed`` when given (warm start along a trajectory), else from each of
        :meth:`cold_answers`, preferring a posture whose joint 1 stays ``cograsp.runtime.arm.ik.JOINT1_MARGIN`` inside
        its limits while the grasp's bearing turns by ``turn`` (min, max) [rad] from here (what is still to come of a
        trajectory). The best answer comes back either way; check ``ok``."""
        p_arm_grasp = np.asarray(p_arm_grasp, dtype=float)
        R = grasp_tool_rotation(p_arm_grasp, n_arm_out)
        if q_seed is not None:
            return self.solve(p_arm_grasp, R, np.asarray(q_seed, dtype=float))
        # cold start: ``cograsp.runtime.arm.ik.choose`` (joint 1 clear of its limits over the coming turn, then the
        # highest wrist; else the closest miss), the same rule as the planner's arm check
        answers = self.cold_answers(p_arm_grasp, R, lambda a: a.ok and is_roomy(a.q, turn))
        return choose(answers, turn)
