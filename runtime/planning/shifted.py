"""Shifted-formation chains: the object follows a corridor and each base rides near its formation place, moved
off it where the place comes too close to an obstacle.

The rigid chain (``rigid.py``) keeps every base exactly at its formation place ``x_o + R(theta_o) p_object_base``.
Near a wall or a table that place can collide while a spot a few centimetres away is free: 6d allows a base
anywhere within its formation radius r_i of the place, and 6b/6c anywhere in the reach annulus of its grasp point.
Here each base gets an offset o(t) from its place, found per corridor point by pushing the base up the
clearance gradient of the bases' configuration-space obstacles, smoothing the offsets along the corridor, and
projecting them back into the formation disk and the reach annulus. The chain is the rigid chain plus a C1 cubic
chain through the offsets, so continuity and the rest conditions hold exactly; the dense re-check decides the
rest, as for every trajectory the planner returns.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.ndimage import distance_transform_edt

from cograsp.runtime.geometry.transforms import rotate_points
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.fields import base_free_raster
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.rigid import rigid_chain, through_poses
from cograsp.runtime.scene.situation import Situation

TARGET_CLEARANCE = 0.03   # [m] a base pushed off its place aims for this much room from obstacles and map edge
PUSH_STEP = 0.02          # [m] most one iteration moves an offset
ITERATIONS = 60
SMOOTHING = 0.25          # Laplacian weight per iteration: offsets change gradually along the corridor
DISK_MARGIN = 0.01        # [m] offsets stay this far inside the formation disk and the reach annulus
RASTER_RESOLUTION = 0.01  # [m] of the clearance raster the push follows
SEPARATION_WANTED = 0.03  # [m] gap the bases keep from each other (grown footprints) when they are pushed


class BaseClearance:
    """Signed clearance of base centres on a raster: distance to the nearest place where the base (footprint and
    margin; bases keep their world yaw) collides or leaves the map, positive in free space and minus the distance
    to free space inside. Used only to push bases; the re-check decides with exact geometry."""

    def __init__(self, situation: Situation, resolution: float = RASTER_RESOLUTION):
        free, origin = base_free_raster(situation.scene, resolution)
        signed = (distance_transform_edt(free) - distance_transform_edt(~free)) * resolution
        gy, gx = np.gradient(signed, resolution)
        norm = np.maximum(np.hypot(gx, gy), 1e-9)
        self.signed, self.grad = signed, np.stack([gx / norm, gy / norm], axis=-1)
        self.origin, self.resolution = origin, resolution

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(clearance (n,) [m], unit gradient (n, 2)) at base centres (n, 2) (nearest cell)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        ny, nx = self.signed.shape
        # (np.minimum / np.maximum: the same integers as np.clip, at a fraction of its call overhead)
        col = np.minimum(np.maximum(np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(np.int64), 0), nx - 1)
        row = np.minimum(np.maximum(np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(np.int64), 0), ny - 1)
        return self.signed[row, col], self.grad[row, col]


class ShiftedBases(NamedTuple):
    """Attributes:
        offsets: (n, 2, 2) offset of each base from its formation place per corridor point [m].
        clearance: (n, 2) base clearance after the push at the corridor points [m] (raster lookup).
    """

    offsets: np.ndarray
    clearance: np.ndarray


def shift_bases(situation: Situation, formation: PairFormation, poses: np.ndarray,
                clearance: BaseClearance | None = None) -> ShiftedBases:
    """Offsets of both bases from their formation places along object poses (n, 3); the first stays 0 (the start
    is the candidates' own configuration)."""
    clearance = clearance or BaseClearance(situation)
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    places = rotate_points(formation.p_object_base, poses[:, 2]) + poses[:, None, :2]    # (n, 2, 2)
    grasps = rotate_points(formation.p_object_grasp, poses[:, 2]) + poses[:, None, :2]   # (n, 2, 2)
    r_min, r_max = formation.reach
    radius = np.maximum(formation.formation_radius - DISK_MARGIN, 0.0)
    offsets = np.zeros((n, 2, 2))
    half = 0.5 * formation.base_box
    for _ in range(ITERATIONS):
        bases = places + offsets
        c, g = clearance(bases.reshape(-1, 2))
        c, g = c.reshape(n, 2), g.reshape(n, 2, 2)
        push = np.clip(TARGET_CLEARANCE - c, 0.0, PUSH_STEP)
        push[0] = 0.0
        # the bases push each other apart along the axis where their grown footprints are closest to touching
        d = bases[:, 1] - bases[:, 0]
        gaps = np.abs(d) - 2 * half[None]                 # (n, 2) per axis: > 0 separates
        axis = np.argmax(gaps, axis=1)
        gap = gaps[np.arange(n), axis]
        short = np.clip(SEPARATION_WANTED - gap, 0.0, PUSH_STEP) * 0.5
        short[0] = 0.0
        if not push.any() and not short.any():
            break
        offsets = offsets + push[..., None] * g
        step = np.zeros((n, 2))
        step[np.arange(n), axis] = np.sign(d[np.arange(n), axis]) * short
        offsets[:, 0] -= step
        offsets[:, 1] += step
        if n > 2:
            offsets[1:-1] += SMOOTHING * (offsets[:-2] + offsets[2:] - 2 * offsets[1:-1])
        offsets = _project(offsets, places, grasps, radius, (r_min + DISK_MARGIN, r_max - DISK_MARGIN))
        offsets[0] = 0.0
    c, _ = clearance((places + offsets).reshape(-1, 2))
    return ShiftedBases(offsets, c.reshape(n, 2))


def _project(offsets: np.ndarray, places: np.ndarray, grasps: np.ndarray, radius: np.ndarray,
             band: tuple[float, float]) -> np.ndarray:
    """Offsets pulled back into the formation disk (|o| <= radius) and the reach annulus around the grasp point
    (a few alternations: both sets are small near the nominal place, which lies in both)."""
    out = offsets
    for _ in range(3):
        norm = _length(out)
        out = out * np.minimum(1.0, radius[None, :, None] / np.maximum(norm, 1e-12))
        arm = places + out - grasps
        length = _length(arm)
        target = np.clip(length, band[0], band[1])
        out = out + arm * (target / np.maximum(length, 1e-12) - 1.0)
    return out


def _length(v: np.ndarray) -> np.ndarray:
    """(n, 2, 1) lengths of vectors (n, 2, 2): ``np.linalg.norm(v, axis=2, keepdims=True)`` to the last bit, at a
    fraction of its overhead."""
    x, y = v[..., 0:1], v[..., 1:2]
    return np.sqrt(x * x + y * y)


def shifted_chain(formation: PairFormation, poses: np.ndarray, offsets: np.ndarray, h: float = 1.0) -> Chain:
    """The rigid chain through object poses (n, 3) plus a C1 cubic chain through the base offsets (n, 2, 2),
    at rest at both ends."""
    chain = rigid_chain(formation, poses, h)
    C = chain.control_points.copy()
    for k in range(2):
        C[:, :, 2 * k:2 * k + 2] += through_poses(offsets[:, k])
    return Chain(C, h)
