"""How far a sampled motion strays from the path it follows, between its setpoints.

A base that is handed setpoints at 50 Hz moves (at best) along the straight chord between two of them, while the
planner verified the curved path in between: the deviation is the largest distance from the path to those chords.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from runtime.timing.path import ChainPath

POINT_AXES = ((0, 1), (2, 3), (4, 5))   # base 1, base 2 and object (x, y) in q
YAW_AXIS = 6


class Deviation(NamedTuple):
    """Attributes:
        position: largest distance [m] of the path from the chords between setpoints, over bases and object.
        per_point: (3,) the same for base 1, base 2 and the object [m].
        yaw: largest object yaw difference [rad] between the path and the linear blend of two setpoints.
    """

    position: float
    per_point: np.ndarray
    yaw: float


def chord_deviation(path: ChainPath, s: np.ndarray, between: int = 8) -> Deviation:
    """Deviation of ``path`` from the chords between setpoints at path parameters s (n,) (non-decreasing)."""
    s = np.asarray(s, dtype=float)
    if len(s) < 2 or path.dofs < 7:
        return Deviation(0.0, np.zeros(3), 0.0)
    u = np.arange(1, between + 1) / (between + 1)
    ends = path.at(s).q
    inner = path.at((s[:-1, None] + u[None, :] * np.diff(s)[:, None]).ravel()).q.reshape(len(s) - 1, between, -1)
    per_point = np.zeros(3)
    for k, (ax, ay) in enumerate(POINT_AXES):
        a = ends[:-1, [ax, ay]][:, None, :]
        b = ends[1:, [ax, ay]][:, None, :]
        p = inner[:, :, [ax, ay]]
        ab = b - a
        den = np.maximum((ab**2).sum(-1), 1e-18)
        w = np.clip(((p - a) * ab).sum(-1) / den, 0.0, 1.0)
        per_point[k] = np.linalg.norm(p - (a + w[..., None] * ab), axis=-1).max()
    yaw_blend = ends[:-1, None, YAW_AXIS] + u[None, :] * np.diff(ends[:, YAW_AXIS])[:, None]
    yaw = float(np.abs(inner[:, :, YAW_AXIS] - yaw_blend).max())
    return Deviation(float(per_point.max()), per_point, yaw)
