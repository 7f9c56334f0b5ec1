"""Geometric orderings of grasp pairs: baselines for the CE model and a sane order when no model is at hand."""

from __future__ import annotations

import numpy as np

from cograsp.runtime.grasping.candidates import GraspCandidates


def pairs_by_grasp_separation(candidates: GraspCandidates) -> np.ndarray:
    """(P, 2) unordered pairs (i < j) on different grasp points, widest grasp-point separation first (ties: the
    bases farther apart first, then index order). Robots holding an object far apart tend to carry it steadily."""
    i, j = np.triu_indices(candidates.m, k=1)
    keep = candidates.grasp_index[i] != candidates.grasp_index[j]
    i, j = i[keep], j[keep]
    grasp = np.linalg.norm(candidates.p_world_grasp[i] - candidates.p_world_grasp[j], axis=1)
    base = np.linalg.norm(candidates.p_world_base[i] - candidates.p_world_base[j], axis=1)
    order = np.lexsort((j, i, -np.round(base, 9), -np.round(grasp, 9)))
    return np.stack([i[order], j[order]], axis=1)
