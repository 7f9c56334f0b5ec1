"""Grasp configuration candidates, exactly as the paper's Appendix A.

For each grasp point at the object's start pose, ``samples`` base positions lie uniformly on the circle of
``sample_radius`` around it. A base is kept when

1. its footprint (grown by the base margin) is inside the map bounds,
2. the grown footprint is clear of every obstacle and of the object,
3. the arm's horizontal line from the base centre to the grasp point crosses no obstacle taller than the grasp
   height and no other part of the object (the last ``ARM_APPROACH_ALLOWANCE`` before the grasp point, where the
   gripper closes around the grasp element, may overlap the object).

Rows come in a fixed order: grasp point index, then sample index (angle ``2 pi k / samples`` from the world x axis).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.world import object_pieces_in_world

ARM_APPROACH_ALLOWANCE = 0.08  # [m] length of the arm's path before the grasp point allowed over the object

REJECTION_REASONS = ("bounds", "obstacle", "object", "arm_obstacle", "arm_object")


class GraspCandidates(NamedTuple):
    """Attributes:
        configs: (m, 4) grasp configurations G = (x_r, y_r, x_g, y_g) [m], world frame, at the start pose.
        grasp_index: (m,) index of each row's grasp point in the object's ``grasp_points``.
        sample_index: (m,) index k of each row's base on its circle (angle 2 pi k / samples).
        rejected: number of sampled bases dropped for each reason in ``REJECTION_REASONS`` (first reason wins).
    """

    configs: np.ndarray
    grasp_index: np.ndarray
    sample_index: np.ndarray
    rejected: dict[str, int]

    @property
    def m(self) -> int:
        return len(self.configs)

    @property
    def p_world_base(self) -> np.ndarray:
        """(m, 2) base positions [m]."""
        return self.configs[:, :2]

    @property
    def p_world_grasp(self) -> np.ndarray:
        """(m, 2) grasp points [m]."""
        return self.configs[:, 2:]


def sample_base_circles(p_world_grasp: np.ndarray, radius: float, samples: int) -> np.ndarray:
    """(g, samples, 2) base positions [m] uniformly on a circle of ``radius`` [m] around each grasp point (g, 2)."""
    angles = 2.0 * np.pi * np.arange(samples) / samples
    offsets = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.asarray(p_world_grasp, dtype=float)[:, None, :] + offsets[None, :, :]


def sample_grasp_candidates(situation: Situation) -> GraspCandidates:
    """The grasp configuration set of a situation (paper App. A), see the module docstring."""
    arm = situation.robots.arm
    geom = situation.geometry
    obj = situation.object
    p_grasp = situation.p_world_grasp_points
    n_grasp, n_samples = len(p_grasp), arm.samples

    bases = sample_base_circles(p_grasp, arm.sample_radius, n_samples).reshape(-1, 2)
    grasps = np.repeat(p_grasp, n_samples, axis=0)
    grasp_index = np.repeat(np.arange(n_grasp), n_samples)
    sample_index = np.tile(np.arange(n_samples), n_grasp)

    lo, hi = geom.base_center_bounds
    in_bounds = np.all((bases >= lo) & (bases <= hi), axis=1)
    hits_obstacle = np.zeros(len(bases), dtype=bool)
    for cobs in geom.base_cspace_obstacles:
        hits_obstacle |= cobs.contains(bases)
    pieces = object_pieces_in_world(obj, situation.T_world_object_start)
    hits_object = np.zeros(len(bases), dtype=bool)
    for piece in pieces:
        hits_object |= piece.minkowski_sum(geom.base_clearance).contains(bases)

    direction = grasps - bases
    length = np.linalg.norm(direction, axis=1, keepdims=True)
    arm_end = bases + direction * np.clip(1.0 - ARM_APPROACH_ALLOWANCE / length, 0.0, 1.0)
    arm_hits_obstacle = np.zeros(len(bases), dtype=bool)
    for o in geom.tall_obstacles(obj.grasp_height):
        arm_hits_obstacle |= o.polygon.intersects_segments(bases, grasps)
    arm_hits_object = np.zeros(len(bases), dtype=bool)
    for piece in pieces:
        arm_hits_object |= piece.intersects_segments(bases, arm_end)

    rejected: dict[str, int] = {}
    remaining = np.ones(len(bases), dtype=bool)
    for reason, bad in zip(REJECTION_REASONS, (~in_bounds, hits_obstacle, hits_object, arm_hits_obstacle,
                                                  arm_hits_object)):
        rejected[reason] = int(np.count_nonzero(remaining & bad))
        remaining &= ~bad
    keep = remaining
    configs = np.concatenate([bases[keep], grasps[keep]], axis=1)
    return GraspCandidates(configs, grasp_index[keep], sample_index[keep], rejected)
