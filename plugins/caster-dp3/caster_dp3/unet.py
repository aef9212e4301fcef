"""The action denoiser: a 1-D conditional U-Net over the ``H`` action rows.

The sequence runs along the time axis with the 10 action numbers as channels. Every residual
block is two convolutions (kernel ``kernel_size``, GroupNorm, Mish) with FiLM between them: a
per-channel scale and bias computed from the conditioning vector ``[diffusion-step embedding,
point feature, start row]``. Levels (``channels``) halve the sequence going down and double it
going up, each level's output joining the way up as a skip connection; a sequence whose length does not divide by
``2 ** (levels - 1)`` is padded (its last row repeated) and the output cropped.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["ConditionalUnet1D", "StepEmbedding"]


class StepEmbedding(nn.Module):
    """Sinusoidal embedding of the diffusion step, then an MLP (Linear, Mish, Linear)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim))

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        frequencies = torch.exp(-math.log(10000.0) * torch.arange(half, device=steps.device, dtype=torch.float32) / max(half - 1, 1))
        angles = steps.float()[:, None] * frequencies[None]
        embedding = torch.cat([angles.sin(), angles.cos()], dim=-1)
        if embedding.shape[-1] < self.dim:
            embedding = nn.functional.pad(embedding, (0, self.dim - embedding.shape[-1]))
        return self.mlp(embedding)


class _Conv(nn.Sequential):
    def __init__(self, inp: int, out: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(inp, out, kernel, padding=kernel // 2), nn.GroupNorm(groups, out), nn.Mish())


class _ResidualBlock(nn.Module):
    """Conv, FiLM(cond), Conv, plus the (1x1-projected) input."""

    def __init__(self, inp: int, out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.first = _Conv(inp, out, kernel, groups)
        self.second = _Conv(out, out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out))
        self.skip = nn.Conv1d(inp, out, 1) if inp != out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.first(x)
        scale, bias = self.film(cond)[:, :, None].chunk(2, dim=1)
        h = self.second(h * (1 + scale) + bias)
        return h + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """``forward(x (B, L, input_dim), steps (B,), cond (B, cond_dim))`` -> the predicted noise
    ``(B, L, input_dim)``."""

    def __init__(self, input_dim: int, cond_dim: int, step_embed_dim: int, channels: tuple[int, ...],
                 kernel_size: int, groups: int) -> None:
        super().__init__()
        self.step = StepEmbedding(step_embed_dim)
        film_dim = step_embed_dim + cond_dim
        self.levels = len(channels)
        widths = [input_dim, *channels]
        self.down = nn.ModuleList()
        for i, (inp, out) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            last = i == self.levels - 1
            self.down.append(nn.ModuleList([
                _ResidualBlock(inp, out, film_dim, kernel_size, groups),
                _ResidualBlock(out, out, film_dim, kernel_size, groups),
                nn.Identity() if last else nn.Conv1d(out, out, 3, stride=2, padding=1),
            ]))
        top = channels[-1]
        self.middle = nn.ModuleList([_ResidualBlock(top, top, film_dim, kernel_size, groups) for _ in range(2)])
        self.up = nn.ModuleList()
        for out, inp in reversed(list(zip(channels[:-1], channels[1:], strict=True))):
            self.up.append(nn.ModuleList([
                _ResidualBlock(2 * inp, out, film_dim, kernel_size, groups),
                _ResidualBlock(out, out, film_dim, kernel_size, groups),
                nn.ConvTranspose1d(out, out, 4, stride=2, padding=1),
            ]))
        self.out = nn.Sequential(_Conv(channels[0], channels[0], kernel_size, groups), nn.Conv1d(channels[0], input_dim, 1))

    def forward(self, x: torch.Tensor, steps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        length = x.shape[1]
        multiple = 2 ** (self.levels - 1)
        padded = -(-length // multiple) * multiple
        h = x.transpose(1, 2)
        if padded != length:
            h = nn.functional.pad(h, (0, padded - length), mode="replicate")
        film = torch.cat([self.step(steps), cond], dim=-1)
        skips = []
        for first, second, down in self.down:
            h = second(first(h, film), film)
            skips.append(h)
            h = down(h)
        for block in self.middle:
            h = block(h, film)
        for (first, second, up), skip in zip(self.up, reversed(skips[1:]), strict=True):
            h = up(second(first(torch.cat([h, skip], dim=1), film), film))
        return self.out(h)[:, :, :length].transpose(1, 2)
