"""How far a sampled motion strays from the path it follows, between its setpoints.

A base that is handed setpoints at 50 Hz moves (at best) along the straight chord between two of them, while the
planner verified the curved path in between: the deviation is the largest distance from the path to those chords
(``chord_deviation``), and, for setpoints on a smoothed path, of the setpoints and their chords from the planner's
path (``setpoint_deviation``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.timing.path import ArcPath, ChainPath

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


def setpoint_deviation(arc: ArcPath, sigma: np.ndarray, q: np.ndarray, between: int = 8) -> Deviation:
    """Deviation from the planner's path (``arc``: by its arc length) of setpoints ``q`` (n, D) that follow it at
    arc lengths sigma (n,) (non-decreasing) but may lie off it (a smoothed path): each setpoint, and each point
    of the chords between them, against the path point at the same arc length. That distance bounds the distance
    to the path from above."""
    sigma = np.asarray(sigma, dtype=float)
    q = np.asarray(q, dtype=float)
    if len(sigma) < 2 or q.shape[1] < 7:
        return Deviation(0.0, np.zeros(3), 0.0)
    u = np.arange(0, between + 1) / (between + 1)
    at = (sigma[:-1, None] + u[None, :] * np.diff(sigma)[:, None]).ravel()
    path_q = arc.path.at(arc.s_of(at)).q.reshape(len(sigma) - 1, between + 1, -1)
    chords = q[:-1, None, :] + u[None, :, None] * np.diff(q, axis=0)[:, None, :]
    gap = chords - path_q
    per_point = np.array([np.hypot(gap[..., ax], gap[..., ay]).max() for ax, ay in POINT_AXES])
    last = q[-1] - arc.path.at(arc.s_of(sigma[-1:])).q[0]
    per_point = np.maximum(per_point, [np.hypot(last[ax], last[ay]) for ax, ay in POINT_AXES])
    yaw = float(max(np.abs(gap[..., YAW_AXIS]).max(), abs(last[YAW_AXIS])))
    return Deviation(float(per_point.max()), per_point, yaw)
