"""How far a sampled motion strays from the path it follows, between its setpoints.

A base that is handed setpoints at 50 Hz moves (at best) along the straight chord between two of them, while the
planner verified the curved path in between: the deviation is the largest distance of those chords (and of the
setpoints themselves, which may lie off the path where it was smoothed) from the path.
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


def chord_deviation(path: ChainPath, s: np.ndarray, q: np.ndarray | None = None, between: int = 8) -> Deviation:
    """Deviation of the chords between setpoints ``q`` (n, D) (default: the path's own points at s) from ``path``,
    for setpoints that follow the path at parameters s (n,) (non-decreasing). Each chord point is compared with the
    path point at the same parameter, which bounds its distance from the path from above."""
    s = np.asarray(s, dtype=float)
    if len(s) < 2 or path.dofs < 7:
        return Deviation(0.0, np.zeros(3), 0.0)
    u = np.arange(0, between + 1) / (between + 1)
    ends = path.at(s).q if q is None else np.asarray(q, dtype=float)
    inner = path.at((s[:-1, None] + u[None, :] * np.diff(s)[:, None]).ravel()).q.reshape(len(s) - 1, between + 1, -1)
    chords = ends[:-1, None, :] + u[None, :, None] * np.diff(ends, axis=0)[:, None, :]
    gap = chords - inner
    per_point = np.array([np.hypot(gap[..., ax], gap[..., ay]).max() for ax, ay in POINT_AXES])
    yaw = float(np.abs(gap[..., YAW_AXIS]).max())
    return Deviation(float(per_point.max()), per_point, yaw)
