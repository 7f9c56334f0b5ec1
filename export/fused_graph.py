"""The CE model for one situation, rewritten for inference: the same weights and the same function, fewer ops.

:class:`cograsp.export.onnx_export.EmbeddingGraph` traces the training model as it is: masks of ones multiplied in, each
Bi-GRU as two ONNX GRUs around two index gathers that reverse the sequence, and the situation features (1, 384)
expanded to every candidate row (m, 384) and concatenated before a linear layer. With no padding these are
identities or constants, so :class:`FusedEmbeddingGraph` exports

- each Bi-GRU as one bidirectional ONNX GRU (the backward direction needs no gathers when nothing is padded);
- ``W [s, h] + b`` as ``W_h h + (W_s s + b)``: the situation part is one row, computed once and broadcast. In
  the context network's Bi-GRU the same part is constant along the sequence, so it joins the GRU's input bias;
- (m, F) tensors without the batch axis, means instead of masked means.

The export still compares the result against the training model (``EmbeddingGraph``) before it writes anything.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

# rows of PyTorch's (r, z, n) gate blocks in ONNX's (z, r, h) order
_GATES_TO_ONNX = (1, 0, 2)


def _onnx_gate_order(w: torch.Tensor) -> torch.Tensor:
    """(3H, ...) PyTorch gate blocks r, z, n -> ONNX z, r, h."""
    blocks = w.chunk(3, dim=0)
    return torch.cat([blocks[g] for g in _GATES_TO_ONNX], dim=0)


class _BidirectionalGRU(torch.autograd.Function):
    """One ONNX GRU (direction bidirectional, linear_before_reset 1) whose input bias may be computed in the graph.

    x (m, 1, F); W (2, 3H, F), R (2, 3H, H) in ONNX gate order; B (2, 6H) = input then recurrent biases.
    Returns (m, 2H): forward outputs then backward outputs at each step. ``forward`` is the reference in torch."""

    @staticmethod
    def forward(ctx, x, W, R, B, hidden: int):
        H = hidden
        xs = x[:, 0]
        outs = []
        for d in range(2):
            gi = xs @ W[d].T + B[d, :3 * H]  # (m, 3H): z, r, h
            h = xs.new_zeros(H)
            ys = [None] * len(xs)
            steps = range(len(xs)) if d == 0 else range(len(xs) - 1, -1, -1)
            for t in steps:
                gh = R[d] @ h + B[d, 3 * H:]
                z = torch.sigmoid(gi[t, :H] + gh[:H])
                r = torch.sigmoid(gi[t, H:2 * H] + gh[H:2 * H])
                n = torch.tanh(gi[t, 2 * H:] + r * gh[2 * H:])
                h = (1 - z) * n + z * h
                ys[t] = h
            outs.append(torch.stack(ys))
        return torch.cat(outs, dim=-1)

    @staticmethod
    def symbolic(g, x, W, R, B, hidden: int):
        y, _ = g.op("GRU", x, W, R, B, hidden_size_i=hidden, direction_s="bidirectional", linear_before_reset_i=1,
                    outputs=2)
        # Y (m, 2, 1, H) -> (m, 2H), forward then backward per step
        return g.op("Reshape", y, g.op("Constant", value_t=torch.tensor([-1, 2 * hidden], dtype=torch.int64)))


class FusedBiGRU(nn.Module):
    """A :class:`cograsp.learning.model.layers.MaskedBiGRU` without padding, as one bidirectional GRU.

    ``split``: the first ``split`` input features are one row shared by every step (the situation features); they
    are passed separately to :meth:`forward` and enter through the input bias."""

    def __init__(self, bigru: nn.Module, split: int = 0):
        super().__init__()
        fwd, bwd = bigru.forward_gru, bigru.backward_gru
        self.hidden = fwd.hidden_size
        W = torch.stack([_onnx_gate_order(g.weight_ih_l0.detach()) for g in (fwd, bwd)])  # (2, 3H, F)
        self.split = split
        self.register_buffer("W_shared", W[:, :, :split].contiguous())
        self.register_buffer("W", W[:, :, split:].contiguous())
        self.register_buffer("R", torch.stack([_onnx_gate_order(g.weight_hh_l0.detach()) for g in (fwd, bwd)]))
        self.register_buffer("b_in", torch.stack([_onnx_gate_order(g.bias_ih_l0.detach()) for g in (fwd, bwd)]))
        self.register_buffer("b_rec", torch.stack([_onnx_gate_order(g.bias_hh_l0.detach()) for g in (fwd, bwd)]))

    def forward(self, x: torch.Tensor, shared: torch.Tensor | None = None) -> torch.Tensor:
        """x (m, F - split), shared (split,) or None -> (m, 2H)."""
        b_in = self.b_in
        if shared is not None:
            b_in = b_in + self.W_shared @ shared  # (2, 3H)
        B = torch.cat([b_in, self.b_rec], dim=1)
        return _BidirectionalGRU.apply(x.unsqueeze(1), self.W, self.R, B, self.hidden)


class SplitLinear(nn.Module):
    """``linear([s, h])`` as ``h W_h^T + (W_s s + b)`` for one shared row s (split,) and per-row h (m, F - split)."""

    def __init__(self, linear: nn.Linear, split: int):
        super().__init__()
        w = linear.weight.detach()
        self.register_buffer("W_shared", w[:, :split].contiguous())
        self.register_buffer("W", w[:, split:].T.contiguous())
        self.register_buffer("b", linear.bias.detach().clone())

    def forward(self, h: torch.Tensor, shared: torch.Tensor) -> torch.Tensor:
        return h @ self.W + (self.W_shared @ shared + self.b)


class FusedSetEncoder(nn.Module):
    """:class:`cograsp.learning.model.layers.SetEncoder` for one unpadded set (n, F) -> (out,)."""

    def __init__(self, enc: nn.Module):
        super().__init__()
        self.head, self.gru, self.out = enc.head, FusedBiGRU(enc.gru), enc.out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.gru(self.head(x)).mean(dim=0))


class FusedSituation(nn.Module):
    """:class:`cograsp.learning.model.ce_model.SituationEncoder`: map (1, 1, H, W), vertices (n, 6), candidates (m, 10)
    -> (map_features + 2 set_features,)."""

    def __init__(self, enc: nn.Module):
        super().__init__()
        self.map = enc.map
        self.vertices, self.candidates = FusedSetEncoder(enc.vertices), FusedSetEncoder(enc.candidates)
        self.size = enc.size

    def forward(self, grid, vertices, candidates) -> torch.Tensor:
        return torch.cat([self.map(grid)[0], self.vertices(vertices), self.candidates(candidates)])


class FusedCenter(nn.Module):
    def __init__(self, net: nn.Module):
        super().__init__()
        self.situation = FusedSituation(net.situation)
        self.head = net.head
        layers = list(net.final)
        self.first = SplitLinear(layers[0], self.situation.size)
        self.rest = nn.Sequential(*layers[1:])

    def forward(self, grid, vertices, candidates) -> torch.Tensor:
        s = self.situation(grid, vertices, candidates)
        return F.normalize(self.rest(self.first(self.head(candidates), s)), dim=-1)


class FusedContext(nn.Module):
    def __init__(self, net: nn.Module):
        super().__init__()
        self.situation = FusedSituation(net.situation)
        self.head = net.head
        self.gru = FusedBiGRU(net.gru, split=self.situation.size)
        self.final = net.final

    def forward(self, grid, vertices, candidates) -> torch.Tensor:
        s = self.situation(grid, vertices, candidates)
        return F.normalize(self.final(self.gru(self.head(candidates), s)), dim=-1)


class FusedEmbeddingGraph(nn.Module):
    """Same inputs and outputs as :class:`cograsp.export.onnx_export.EmbeddingGraph`: map (1, 1, H, W), vertices (1, n,
    6), candidates (1, m, 10) -> center (m, d), context (m, d) [, affinity (m, m)]."""

    def __init__(self, model: nn.Module, affinity_in_graph: bool = False):
        super().__init__()
        self.center, self.context = FusedCenter(model.center), FusedContext(model.context)
        self.affinity_in_graph = affinity_in_graph

    def forward(self, grid: torch.Tensor, vertices: torch.Tensor, candidates: torch.Tensor):
        v, c = vertices[0], candidates[0]
        E_c, E_x = self.center(grid, v, c), self.context(grid, v, c)
        if self.affinity_in_graph:
            return E_c, E_x, E_c @ E_x.T
        return E_c, E_x
