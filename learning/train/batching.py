"""Samples -> padded tensors. Features come from ``cograsp.runtime.ranking.features``, so training sees the
ranker's inputs."""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np
import torch

from cograsp.runtime.ranking.features import Normalisation, build_inputs, map_canvas, map_window, same_grasp_mask
from cograsp.runtime.ranking.sample import LABEL_UNKNOWN, SituationSample


class Prepared(NamedTuple):
    """One sample's model inputs, with labels (m, m), same-grasp mask (m, m) and searched-infeasible mask (m, m)
    (``meta["searched_infeasible"]``: pairs the planner searched and rejected) in canonical order."""

    sample: SituationSample
    map: np.ndarray  # (1, H, W)
    vertices: np.ndarray  # (n, 6)
    candidates: np.ndarray  # (m, 10)
    order: np.ndarray  # (m,)
    labels: np.ndarray  # (m, m) int8
    same_grasp: np.ndarray  # (m, m) bool
    searched: np.ndarray  # (m, m) bool

    @property
    def m(self) -> int:
        return len(self.order)


class Batch(NamedTuple):
    map: torch.Tensor  # (B, 1, H, W)
    vertices: torch.Tensor  # (B, n, 6)
    vertex_mask: torch.Tensor  # (B, n)
    candidates: torch.Tensor  # (B, m, 10)
    candidate_mask: torch.Tensor  # (B, m)

    def inputs(self):
        return (self.map, self.vertices, self.vertex_mask, self.candidates, self.candidate_mask)


def prepare(samples, norm: Normalisation) -> list[Prepared]:
    """Model inputs of every sample; canvases are computed once per distinct raster and window."""
    canvases: dict[str, np.ndarray] = {}
    out = []
    for s in samples:
        window = map_window(s)
        key = hashlib.sha1(np.packbits(s.raster.occupied).tobytes() + np.asarray(s.raster.origin).tobytes()
                           + np.float64(s.raster.resolution).tobytes() + window.origin.tobytes()).hexdigest()
        if key not in canvases:
            canvases[key] = map_canvas(s.raster, origin=window.origin)
        x = build_inputs(s, norm, canvases[key], window)
        labels = (np.full((s.m, s.m), LABEL_UNKNOWN, np.int8) if s.labels is None
                  else np.asarray(s.labels, np.int8)[np.ix_(x.order, x.order)])
        same = same_grasp_mask(np.asarray(s.configs)[x.order])
        out.append(Prepared(s, x.map[0], x.vertices[0], x.candidates[0], x.order, labels, same,
                            searched_mask(s)[np.ix_(x.order, x.order)]))
    return out


def searched_mask(s: SituationSample) -> np.ndarray:
    """(m, m) bool, symmetric: the pairs listed in ``meta["searched_infeasible"]`` (input order)."""
    mask = np.zeros((s.m, s.m), bool)
    pairs = np.asarray(s.meta.get("searched_infeasible", []), dtype=int).reshape(-1, 2)
    mask[pairs[:, 0], pairs[:, 1]] = mask[pairs[:, 1], pairs[:, 0]] = True
    return mask


def collate(items: list[Prepared]) -> Batch:
    """Right-pad vertices and candidates to the longest in the batch, with float masks."""
    B = len(items)
    n = max(len(p.vertices) for p in items)
    m = max(p.m for p in items)
    vert = np.zeros((B, n, items[0].vertices.shape[1]), np.float32)
    vmask = np.zeros((B, n), np.float32)
    cand = np.zeros((B, m, items[0].candidates.shape[1]), np.float32)
    cmask = np.zeros((B, m), np.float32)
    for b, p in enumerate(items):
        vert[b, : len(p.vertices)] = p.vertices
        vmask[b, : len(p.vertices)] = 1.0
        cand[b, : p.m] = p.candidates
        cmask[b, : p.m] = 1.0
    grid = np.stack([p.map for p in items]).astype(np.float32)
    return Batch(*(torch.from_numpy(a) for a in (grid, vert, vmask, cand, cmask)))
