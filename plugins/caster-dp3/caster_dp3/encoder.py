"""The point encoder: a per-point MLP with LayerNorm, max-pooled to one feature per cloud.

Each point is its xyz in ``A`` (m) and the one-hot of its entity, so the feature knows which
points are the held mug and which the peg. Linear, LayerNorm, ReLU per hidden width; the
max over the points; then a Linear and a LayerNorm to ``out_dim``.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["PointEncoder"]


class PointEncoder(nn.Module):
    def __init__(self, num_entities: int, hidden: tuple[int, ...], out_dim: int) -> None:
        super().__init__()
        self.num_entities = num_entities
        layers: list[nn.Module] = []
        width = 3 + num_entities
        for size in hidden:
            layers += [nn.Linear(width, size), nn.LayerNorm(size), nn.ReLU()]
            width = size
        self.per_point = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(width, out_dim), nn.LayerNorm(out_dim))

    def forward(self, points: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """``points (B, N, 3)``, ``labels (B, N)`` entity indices -> ``(B, out_dim)``."""
        onehot = nn.functional.one_hot(labels, self.num_entities).to(points.dtype)
        features = self.per_point(torch.cat([points, onehot], dim=-1))
        return self.head(features.max(dim=1).values)
