"""Rigid-formation chains: the object follows a path and each base rides at its formation place.

A formation whose bases keep their start offsets in the object frame satisfies the annulus (6b, 6c) and the
formation constraint (6d) by construction; only collisions and the base separation remain, and the dense re-check
decides those. The prefilter's relaxed corridor is such a path, so many pairs need neither regions nor the NLP.

Each base's control points come from the formation place ``x_o + R(theta_o) p_object_base`` at a segment's end
points, with tangents through the map's Jacobian there: C1 continuity and the rest conditions hold exactly, and
the base stays within the small error of a cubic following a rotation of its place.
"""

from __future__ import annotations

import numpy as np

from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.formation import PairFormation


def attach_formation(formation: PairFormation, object_control: np.ndarray, h: float = 1.0) -> Chain:
    """The pair's chain for an object path given by control points (M, 4, 3) of (x_o, y_o, theta_o) [m, rad] and
    the segment time h [s]."""
    C = np.asarray(object_control, dtype=float)
    out = np.empty(C.shape[:2] + (7,))
    out[:, :, 4:7] = C
    d_start = C[:, 1] - C[:, 0]            # (M, 3) control-point steps at both ends of each segment
    d_end = C[:, 3] - C[:, 2]
    for k in range(2):
        bx, by = formation.p_object_base[k]
        for end, col in ((0, 0), (3, 3)):
            c, s = np.cos(C[:, end, 2]), np.sin(C[:, end, 2])
            out[:, col, 2 * k] = C[:, end, 0] + c * bx - s * by
            out[:, col, 2 * k + 1] = C[:, end, 1] + s * bx + c * by
        c0, s0 = np.cos(C[:, 0, 2]), np.sin(C[:, 0, 2])
        c3, s3 = np.cos(C[:, 3, 2]), np.sin(C[:, 3, 2])
        # d(place)/d(yaw) = R'(yaw) b
        out[:, 1, 2 * k] = out[:, 0, 2 * k] + d_start[:, 0] + (-s0 * bx - c0 * by) * d_start[:, 2]
        out[:, 1, 2 * k + 1] = out[:, 0, 2 * k + 1] + d_start[:, 1] + (c0 * bx - s0 * by) * d_start[:, 2]
        out[:, 2, 2 * k] = out[:, 3, 2 * k] - d_end[:, 0] - (-s3 * bx - c3 * by) * d_end[:, 2]
        out[:, 2, 2 * k + 1] = out[:, 3, 2 * k + 1] - d_end[:, 1] - (c3 * bx - s3 * by) * d_end[:, 2]
    return Chain(out, h)


def through_poses(poses: np.ndarray) -> np.ndarray:
    """Object control points (n - 1, 4, 3) of a C1 cubic chain through the poses (n, 3), one segment between
    consecutive poses, tangents of the neighbours' difference (Catmull-Rom) and at rest at both ends."""
    P = np.asarray(poses, dtype=float)
    tangent = np.zeros_like(P)
    tangent[1:-1] = 0.5 * (P[2:] - P[:-2])
    return np.stack([P[:-1], P[:-1] + tangent[:-1] / 3, P[1:] - tangent[1:] / 3, P[1:]], axis=1)


def rigid_chain(formation: PairFormation, poses: np.ndarray, h: float = 1.0) -> Chain:
    """The rigid-formation chain through object poses (n, 3) (n >= 2), segment time h [s]."""
    if len(poses) < 2:
        raise ValueError(f"a chain needs at least 2 object poses, got {len(poses)}")
    return attach_formation(formation, through_poses(poses), h)
