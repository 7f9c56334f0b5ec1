"""Tool targets of the mission's arm setpoints (arm base frame). PROVISIONAL: the judge branch replaces this file
with the version checked in the twin."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

ARM_BASE_HEIGHT = 0.13        # [m] the Dingo-O top plate, where the arm is mounted
HOME_TOOL = (0.35, 0.0, 0.45)  # [m] arm base frame
WRIST_DISTANCE = 0.40
LAST_LINK = 0.235


class ToolTarget(NamedTuple):
    p_arm_tool: np.ndarray
    quat_arm_tool: np.ndarray


class GraspHeights(NamedTuple):
    rest: float
    carry: float
    pre_grasp: float


def grasp_tool_rotation(p_arm_grasp: np.ndarray) -> np.ndarray:
    x, y = float(p_arm_grasp[0]), float(p_arm_grasp[1])
    r = math.hypot(x, y)
    bearing = math.atan2(y, x)
    c = (r * r + LAST_LINK * LAST_LINK - WRIST_DISTANCE ** 2) / (2.0 * r * LAST_LINK) if r > 1e-9 else 1.0
    psi = bearing + math.acos(min(max(c, -1.0), 1.0))
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[0.0, -s, c], [0.0, c, s], [-1.0, 0.0, 0.0]])


def quaternion_of(R: np.ndarray) -> np.ndarray:
    tr = np.trace(R)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
    q = np.zeros(4)
    q[i] = 0.25 * s
    q[j] = (R[j, i] + R[i, j]) / s
    q[k] = (R[k, i] + R[i, k]) / s
    q[3] = (R[k, j] - R[j, k]) / s
    return q


def arm_frame_point(p_world_base, base_yaw: float, p_world: np.ndarray) -> np.ndarray:
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    d = np.asarray(p_world, dtype=float) - np.array([p_world_base[0], p_world_base[1], ARM_BASE_HEIGHT])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


def tool_target(p_world_base, base_yaw: float, p_world_grasp) -> ToolTarget:
    p = arm_frame_point(p_world_base, base_yaw, p_world_grasp)
    return ToolTarget(p, quaternion_of(grasp_tool_rotation(p)))


def grasp_heights(situation, clearance: float = 0.08) -> GraspHeights:
    obj = situation.object
    table = next((o for o in situation.scene.obstacles if o.name == situation.start_table), None)
    rest = (table.height if table is not None else obj.underside_height) + 0.5 * obj.thickness
    return GraspHeights(rest, obj.grasp_height, rest + clearance)
