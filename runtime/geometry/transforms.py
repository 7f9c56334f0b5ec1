"""Planar rigid transforms. A pose (x [m], y [m], yaw [rad]) maps a body frame into the world frame."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


def rotation(yaw: float) -> np.ndarray:
    """(2, 2) rotation matrix of ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def wrap_angle(yaw: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(yaw) + np.pi) % (2.0 * np.pi) - np.pi if isinstance(yaw, np.ndarray) else (
        (yaw + math.pi) % (2.0 * math.pi) - math.pi
    )


class Pose2(NamedTuple):
    """``T_world_body``: a body frame's position [m] and yaw [rad] in the world frame."""

    x: float
    y: float
    yaw: float

    @property
    def translation(self) -> np.ndarray:
        """(2,) position [m]."""
        return np.array([self.x, self.y])

    def apply(self, p_body: np.ndarray) -> np.ndarray:
        """Map points (n, 2) or (2,) from the body frame into the world frame."""
        p_body = np.asarray(p_body, dtype=float)
        return p_body @ rotation(self.yaw).T + self.translation

    def inverse_apply(self, p_world: np.ndarray) -> np.ndarray:
        """Map points (n, 2) or (2,) from the world frame into the body frame."""
        p_world = np.asarray(p_world, dtype=float)
        return (p_world - self.translation) @ rotation(self.yaw)

    def compose(self, T_body_other: Pose2) -> Pose2:
        """``T_world_other = T_world_body * T_body_other``."""
        p = self.apply(np.array([T_body_other.x, T_body_other.y]))
        return Pose2(float(p[0]), float(p[1]), float(wrap_angle(self.yaw + T_body_other.yaw)))

    def matrix(self) -> np.ndarray:
        """(3, 3) homogeneous matrix."""
        T = np.eye(3)
        T[:2, :2] = rotation(self.yaw)
        T[:2, 2] = self.translation
        return T


def rotate_points(points: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, k, 2): the points (k, 2) turned by each of the yaws (n,) [rad] about the origin."""
    p = np.asarray(points, dtype=float)
    c, s = np.cos(np.asarray(yaw, dtype=float))[:, None], np.sin(np.asarray(yaw, dtype=float))[:, None]
    return np.stack([c * p[None, :, 0] - s * p[None, :, 1], s * p[None, :, 0] + c * p[None, :, 1]], axis=-1)
