"""Building blocks: MLP heads with LayerNorm after every hidden linear layer, a Bi-GRU that honours padding."""

from __future__ import annotations

import torch
from torch import nn


class MLP(nn.Sequential):
    """Linear -> LayerNorm -> ReLU for every hidden layer; the last linear layer is plain when ``plain_last``."""

    def __init__(self, sizes: list[int], plain_last: bool = False):
        layers: list[nn.Module] = []
        for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
            layers.append(nn.Linear(a, b))
            if not (plain_last and k == len(sizes) - 2):
                layers += [nn.LayerNorm(b), nn.ReLU()]
        super().__init__(*layers)


def reverse_valid(x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """(B, L, F): each row's first ``lengths[b]`` steps reversed in place, padding left where it is.

    Its own inverse. Right-padded rows then run through a forward GRU as if reversed within their length."""
    L = x.shape[1]
    t = torch.arange(L, device=x.device).unsqueeze(0)
    n = lengths.unsqueeze(1)
    idx = torch.where(t < n, n - 1 - t, t)
    return torch.gather(x, 1, idx.unsqueeze(-1).expand(-1, -1, x.shape[2]))


class MaskedBiGRU(nn.Module):
    """A bidirectional GRU over right-padded sequences: padded steps never reach a valid step's output.

    The forward direction runs as is (padding comes after every valid step); the backward direction runs over each
    row reversed within its length. Outputs at padded steps are zero."""

    def __init__(self, input_size: int, hidden: int):
        super().__init__()
        self.forward_gru = nn.GRU(input_size, hidden, batch_first=True)
        self.backward_gru = nn.GRU(input_size, hidden, batch_first=True)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """x (B, L, F), mask (B, L) float 1/0 -> (B, L, 2 * hidden)."""
        lengths = mask.sum(1).long()
        fwd, _ = self.forward_gru(x)
        bwd, _ = self.backward_gru(reverse_valid(x, lengths))
        return torch.cat([fwd, reverse_valid(bwd, lengths)], dim=-1) * mask.unsqueeze(-1)


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, L, F) -> (B, F): mean over valid steps."""
    return (x * mask.unsqueeze(-1)).sum(1) / mask.sum(1, keepdim=True).clamp(min=1.0)


class SetEncoder(nn.Module):
    """Elements -> MLP head -> Bi-GRU -> mean over valid elements -> linear (paper Fig. 4, V and G branches)."""

    def __init__(self, features: int, hidden: int, out: int):
        super().__init__()
        self.head = MLP([features, hidden, hidden])
        self.gru = MaskedBiGRU(hidden, hidden)
        self.out = MLP([2 * hidden, out])

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.out(masked_mean(self.gru(self.head(x), mask), mask))
