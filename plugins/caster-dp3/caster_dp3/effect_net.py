"""The effect denoiser: a residual MLP over the ``E x 9`` effect rows, flattened.

The effect rows are one short, unordered set (an entity each), not a sequence in time: a
convolution along them would relate entities by their position in the skill's key, and
padding ``E = 2`` rows to the U-Net's length would spend most of its work on padding. So the
denoiser is an MLP: a Linear in, ``blocks`` residual blocks (Linear, LayerNorm, FiLM from
``[diffusion-step embedding, point feature, start row]``, Mish, Linear), a Linear out.
"""

from __future__ import annotations

import torch
from torch import nn

from caster_dp3.unet import StepEmbedding

__all__ = ["EffectDenoiser"]


class _Block(nn.Module):
    def __init__(self, width: int, cond_dim: int) -> None:
        super().__init__()
        self.first = nn.Linear(width, width)
        self.norm = nn.LayerNorm(width)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * width))
        self.second = nn.Linear(width, width)

    def forward(self, h: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).chunk(2, dim=-1)
        y = self.norm(self.first(h)) * (1 + scale) + bias
        return h + self.second(nn.functional.mish(y))


class EffectDenoiser(nn.Module):
    """``forward(x (B, E, 9), steps (B,), cond (B, cond_dim))`` -> the predicted noise ``(B, E, 9)``."""

    def __init__(self, rows: int, columns: int, cond_dim: int, step_embed_dim: int, hidden: int, blocks: int) -> None:
        super().__init__()
        self.rows, self.columns = rows, columns
        self.step = StepEmbedding(step_embed_dim)
        film_dim = step_embed_dim + cond_dim
        self.inp = nn.Linear(rows * columns, hidden)
        self.blocks = nn.ModuleList([_Block(hidden, film_dim) for _ in range(blocks)])
        self.out = nn.Sequential(nn.LayerNorm(hidden), nn.Mish(), nn.Linear(hidden, rows * columns))

    def forward(self, x: torch.Tensor, steps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        film = torch.cat([self.step(steps), cond], dim=-1)
        h = self.inp(x.flatten(1))
        for block in self.blocks:
            h = block(h, film)
        return self.out(h).view(-1, self.rows, self.columns)
