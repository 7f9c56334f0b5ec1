"""Rotations in 3-D: quaternions (x, y, z, w), rotation matrices, rotation vectors, yaw about z and Kortex's Euler
angles.

Every conversion between them is written here once; the bus messages, the arm poses, the drivers and the twin
call these.
"""

from __future__ import annotations

import math

import numpy as np


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` [rad] about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_yaw(q) -> float:
    """Yaw [rad] about z of a quaternion (x, y, z, w): the heading of its x axis in the x-y plane."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_to_euler_deg(q) -> tuple[float, float, float]:
    """Kortex's theta_x, theta_y, theta_z [deg] (rotations about fixed x, then y, then z) of (x, y, z, w)."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def matrix_quaternion(R: np.ndarray) -> np.ndarray:
    """(4,) (x, y, z, w) of a rotation matrix (3, 3)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    x = math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2.0
    y = math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2.0
    z = math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2.0
    return np.array([math.copysign(x, R[2, 1] - R[1, 2]), math.copysign(y, R[0, 2] - R[2, 0]),
                     math.copysign(z, R[1, 0] - R[0, 1]), w])


def quaternion_matrix(q) -> np.ndarray:
    """(3, 3) rotation of an (x, y, z, w) quaternion (normalised here)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quaternion_multiply(a, b) -> np.ndarray:
    """Hamilton product a b of two (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def rotation_vector_quaternion(v: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of the rotation by the rotation vector ``v`` (3,) [rad]."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    s = math.sin(angle / 2.0) / angle
    return np.array([v[0] * s, v[1] * s, v[2] * s, math.cos(angle / 2.0)])
