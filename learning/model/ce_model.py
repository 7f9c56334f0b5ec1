"""The CE model (paper Sec. III-A, Fig. 4): a center and a context embedding network, unit-length embeddings.

Inputs are :mod:`cograsp.runtime.ranking.features` arrays, padded into batches: map (B, 1, H, W), vertices (B, n, 6)
with mask (B, n), candidates (B, m, 10) in canonical order with mask (B, m). Masks are float 1 (valid) / 0 (padding).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cograsp.learning.model.config import ModelConfig
from cograsp.learning.model.layers import MLP, MaskedBiGRU, SetEncoder
from cograsp.learning.model.map_encoder import make_map_encoder
from cograsp.runtime.ranking.features import CANDIDATE_FEATURES, VERTEX_FEATURES


class SituationEncoder(nn.Module):
    """Map, object vertices and the whole candidate set -> one feature vector per situation."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.map = make_map_encoder(cfg.map_encoder, cfg.map_features, cfg.map_weights)
        self.vertices = SetEncoder(len(VERTEX_FEATURES), cfg.hidden, cfg.set_features)
        self.candidates = SetEncoder(len(CANDIDATE_FEATURES), cfg.hidden, cfg.set_features)
        self.size = cfg.map_features + 2 * cfg.set_features

    def forward(self, grid, vert, vmask, cand, cmask) -> torch.Tensor:
        return torch.cat([self.map(grid), self.vertices(vert, vmask), self.candidates(cand, cmask)], dim=-1)


class CenterNetwork(nn.Module):
    """e_center = f_center(G_center, Phi) for every candidate at once: (B, m, d)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.situation = SituationEncoder(cfg)
        self.head = MLP([len(CANDIDATE_FEATURES), cfg.hidden, cfg.hidden])
        self.final = MLP([self.situation.size + cfg.hidden, 4 * cfg.hidden, 2 * cfg.hidden, cfg.embedding_size],
                         plain_last=True)

    def forward(self, grid, vert, vmask, cand, cmask) -> torch.Tensor:
        s = self.situation(grid, vert, vmask, cand, cmask)
        h = self.head(cand)
        x = torch.cat([s.unsqueeze(1).expand(-1, h.shape[1], -1), h], dim=-1)
        return F.normalize(self.final(x), dim=-1) * cmask.unsqueeze(-1)


class ContextNetwork(nn.Module):
    """E_context = f_context(G, Phi): per-candidate heads joined with the situation, a Bi-GRU along the canonical
    order, a final MLP: (B, m, d)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.situation = SituationEncoder(cfg)
        self.head = MLP([len(CANDIDATE_FEATURES), cfg.hidden, cfg.hidden])
        self.gru = MaskedBiGRU(self.situation.size + cfg.hidden, 2 * cfg.hidden)
        self.final = MLP([4 * cfg.hidden, 4 * cfg.hidden, 2 * cfg.hidden, cfg.embedding_size], plain_last=True)

    def forward(self, grid, vert, vmask, cand, cmask) -> torch.Tensor:
        s = self.situation(grid, vert, vmask, cand, cmask)
        h = self.head(cand)
        x = torch.cat([s.unsqueeze(1).expand(-1, h.shape[1], -1), h], dim=-1)
        return F.normalize(self.final(self.gru(x, cmask)), dim=-1) * cmask.unsqueeze(-1)


class CEModel(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.center = CenterNetwork(cfg)
        self.context = ContextNetwork(cfg)

    def forward(self, grid, vert, vmask, cand, cmask) -> tuple[torch.Tensor, torch.Tensor]:
        """(E_center, E_context), each (B, m, d), zero rows at padding."""
        return self.center(grid, vert, vmask, cand, cmask), self.context(grid, vert, vmask, cand, cmask)


def affinity(E_center: torch.Tensor, E_context: torch.Tensor) -> torch.Tensor:
    """(B, m, m) A_ij = e_center_i . e_context_j."""
    return E_center @ E_context.transpose(-1, -2)


def tuple_affinity(E_center: torch.Tensor, E_context: torch.Tensor, center: int, partners) -> torch.Tensor:
    """Sec. III-D for one situation (m, d): e_center . mean of the N - 1 partners' context embeddings."""
    return E_center[center] @ E_context[list(partners)].mean(0)
