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

#: wrist centre (joints 5 and 6) to the tool point along the approach: 105 mm flange + 130 mm gripper [m]
WRIST_TO_TOOL = 0.235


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


def dh_frames_batch(q: np.ndarray) -> np.ndarray:
    """(n, 7, 4, 4) ``T_base_frame_i`` for i = 0..6 at joint angles ``q`` (n, 6) [rad]: :func:`dh_frames` for many
    postures at once (the planner's arm check evaluates every sample of a trajectory in one call)."""
    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    out = np.empty((n, N_JOINTS + 1, 4, 4))
    out[:, 0] = np.eye(4)
    for i, row in enumerate(DH):
        ca, sa = np.cos(row.alpha), np.sin(row.alpha)
        th = q[:, i] + row.offset
        ct, st = np.cos(th), np.sin(th)
        A = np.zeros((n, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, row.a * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, row.a * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, row.d
        A[:, 3, 3] = 1.0
        out[:, i + 1] = out[:, i] @ A
    return out


def tool_jacobian_batch(frames: np.ndarray) -> np.ndarray:
    """(n, 6, 6) geometric Jacobians (tool point velocity [m/s] over angular velocity [rad/s], arm base frame) from
    the frames (n, 7, 4, 4) of :func:`dh_frames_batch`: joint i turns about z of DH frame i-1."""
    z = frames[:, :-1, :3, 2]                              # (n, 6, 3)
    o = frames[:, :-1, :3, 3]
    p = frames[:, -1, None, :3, 3]                         # (n, 1, 3)
    return np.concatenate([np.cross(z, p - o), z], axis=2).transpose(0, 2, 1)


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
