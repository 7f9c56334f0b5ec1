"""Map encoders: (B, 1, H, W) canvas in [0, 1] -> (B, F) features (paper Fig. 4, M branch)."""

from __future__ import annotations

import torch
from torch import nn

from cograsp.learning.model.layers import MLP
from cograsp.learning.model.resnet import ResNet18


class SmallCNN(nn.Module):
    """Four stride-2 convolutions and a 2 x 4 pooled grid: keeps where the walls are, trains on a CPU."""

    def __init__(self, out_features: int):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(1, 16, 5, 2, 2), nn.ReLU(),
            nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, 2, 1), nn.ReLU(),
            nn.AdaptiveAvgPool2d((2, 4)),
        )
        self.head = MLP([64 * 8, out_features])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(torch.flatten(self.conv(x), 1))


class ResNetMapEncoder(nn.Module):
    """ResNet-18 over the canvas repeated to three channels; ``fc`` is the head. With ImageNet ``weights`` (a
    torchvision-layout state dict file) everything but ``fc`` is frozen and kept in eval mode (batch norm too)."""

    def __init__(self, out_features: int, weights: str | None = None):
        super().__init__()
        self.net = ResNet18()
        self.frozen = weights is not None
        if weights is not None:
            state = torch.load(weights, map_location="cpu", weights_only=True)
            state = {k: v for k, v in state.items() if not k.startswith("fc.")}
            missing, unexpected = self.net.load_state_dict(state, strict=False)
            if unexpected or set(missing) - {"fc.weight", "fc.bias"}:
                raise ValueError(f"{weights}: not a torchvision resnet18 state dict (missing {missing[:4]},"
                                 f" unexpected {unexpected[:4]})")
            for p in self.net.parameters():
                p.requires_grad_(False)
        self.net.fc = nn.Linear(512, out_features)

    def train(self, mode: bool = True):
        super().train(mode)
        if self.frozen:
            self.net.eval()  # frozen batch-norm statistics
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.net(x.expand(-1, 3, -1, -1)))


def make_map_encoder(kind: str, out_features: int, weights: str | None = None) -> nn.Module:
    if kind == "small_cnn":
        return SmallCNN(out_features)
    if kind == "resnet18":
        return ResNetMapEncoder(out_features, weights)
    raise ValueError(f"unknown map encoder {kind!r} (allowed: small_cnn, resnet18)")
