"""One skill's model: the point encoder and a denoiser, conditioned on ``[point feature, start row]``."""

from __future__ import annotations

import torch
from torch import nn

from caster_core.skills import ACTION_SIZE
from caster_dp3.config import DP3Config
from caster_dp3.effect_net import EffectDenoiser
from caster_dp3.encoder import PointEncoder
from caster_dp3.unet import ConditionalUnet1D

__all__ = ["SkillNet", "build_net"]


class SkillNet(nn.Module):
    def __init__(self, encoder: PointEncoder, denoiser: nn.Module) -> None:
        super().__init__()
        self.encoder = encoder
        self.denoiser = denoiser

    def condition(self, points: torch.Tensor, labels: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """``(B, encoder_dim + 10)``: the clouds' feature and the (normalised) start rows."""
        return torch.cat([self.encoder(points, labels), start], dim=-1)

    def forward(self, x: torch.Tensor, steps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.denoiser(x, steps, cond)


def build_net(config: DP3Config, target: str, num_entities: int, rows: int, columns: int) -> SkillNet:
    """A freshly initialised model (from torch's current random state) for ``target``
    ``actions`` (a U-Net over ``rows`` steps) or ``effects`` (an MLP over ``rows`` entities)."""
    encoder = PointEncoder(num_entities, tuple(config.encoder_hidden), config.encoder_dim)
    cond_dim = config.encoder_dim + ACTION_SIZE
    if target == "actions":
        denoiser: nn.Module = ConditionalUnet1D(columns, cond_dim, config.step_embed_dim, tuple(config.channels),
                                                config.kernel_size, config.groups)
    else:
        denoiser = EffectDenoiser(rows, columns, cond_dim, config.step_embed_dim, config.effect_hidden, config.effect_blocks)
    return SkillNet(encoder, denoiser)
