"""Kinova Gen3-lite kinematics, modelled from its published parameters, and an independent numpy forward kinematics.

Source of the numbers (public facts, nothing copied): Kinova, *Gen3 lite User Guide*, section "Kinematics"
(classical Denavit-Hartenberg table of the arm with its two-finger gripper) and the product specification of the
joint ranges. Cross-checked against the modified-DH table of the Gen3 lite in the open "robot kinematics
catalogue" (d1 = 243.25 mm, a2 = 280 mm, d4 = 245 mm, |d5| = 57 mm, flange 105 mm) and against FACTS.md: the
tool frame lies at most 0.763 m from the shoulder point over random joint angles (this table gives 0.7634 m).

Classical DH convention: ``T_{i-1,i} = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; frame 0 is the arm base
(z up, on the mounting plate), frame 6 is the tool frame between the finger pads (z along the approach).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from runtime.mission.arm_poses import WRIST_TO_TOOL


class DhRow(NamedTuple):
    """One classical DH row: alpha [rad], a [m], d [m], theta offset [rad]."""

    alpha: float
    a: float
    d: float
    offset: float


PI = np.pi
#: classical DH rows of joints 1..6 (Gen3 lite User Guide); d6 = 105 mm flange + 130 mm gripper to the tool frame
DH: tuple[DhRow, ...] = (
    DhRow(PI / 2, 0.0, 0.2433, 0.0),     # base to shoulder: 128.3 + 115 mm
    DhRow(PI, 0.280, 0.030, PI / 2),     # upper arm
    DhRow(PI / 2, 0.0, 0.020, PI / 2),   # elbow
    DhRow(PI / 2, 0.0, 0.245, PI / 2),   # forearm: 140 + 105 mm
    DhRow(PI / 2, 0.0, 0.057, PI),       # wrist: 2 x 28.5 mm
    DhRow(0.0, 0.0, WRIST_TO_TOOL, PI / 2),  # wrist to tool: 105 mm + 130 mm gripper
)
#: joint ranges [rad] (spec: +-154.1, +-150.1, +-150.1, +-148.98, +-144.97, +-148.98 degrees)
JOINT_LIMITS = np.radians([154.1, 150.1, 150.1, 148.98, 144.97, 148.98])
#: joint speed limit [rad/s] (spec: 25 cm/s at the tool, joints up to about 1.6 rad/s)
JOINT_SPEED = 1.6
N_JOINTS = 6
SHOULDER_HEIGHT = DH[0].d  # [m] above the arm base
FLANGE_TO_TOOL = 0.130     # [m] gripper length from the wrist flange to the tool frame


def dh_transform(row: DhRow, q: float) -> np.ndarray:
    """(4, 4) ``T_{i-1,i}`` of one DH row at joint angle ``q`` [rad]."""
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    ct, st = np.cos(q + row.offset), np.sin(q + row.offset)
    return np.array([
        [ct, -st * ca, st * sa, row.a * ct],
        [st, ct * ca, -ct * sa, row.a * st],
        [0.0, sa, ca, row.d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """Seven (4, 4) ``T_base_frame_i`` for i = 0..6 at joint angles ``q`` (6,) [rad]; the last is the tool frame."""
    T = np.eye(4)
    frames = [T]
    for row, qi in zip(DH, np.asarray(q, dtype=float)):
        T = T @ dh_transform(row, qi)
        frames.append(T)
    return frames


def tool_pose(q: np.ndarray) -> np.ndarray:
    """(4, 4) ``T_base_tool`` at joint angles ``q`` (6,) [rad]."""
    return dh_frames(q)[-1]


def fixed_part(row: DhRow) -> np.ndarray:
    """(4, 4) the constant part of a DH row after the joint rotation: ``Rz(offset) Tz(d) Tx(a) Rx(alpha)``."""
    return dh_transform(row, 0.0)


def max_reach_from_shoulder(samples: int = 20000, seed: int = 0) -> float:
    """Largest tool distance [m] from the shoulder point over random joint angles within the limits."""
    rng = np.random.default_rng(seed)
    best = 0.0
    for q in rng.uniform(-JOINT_LIMITS, JOINT_LIMITS, size=(samples, N_JOINTS)):
        p = tool_pose(q)[:3, 3]
        best = max(best, float(np.linalg.norm(p - [0.0, 0.0, SHOULDER_HEIGHT])))
    return best
