"""The config of the ``dp3_policy`` and ``dp3_short`` Policies. Light: imports neither torch nor
the implementation.

The network is the skill sampler's (:mod:`caster_dp3.network`: the point encoder, the 1-D
conditional U-Net, :mod:`caster_dp3.schedule`'s DDPM training and DDIM sampling) with a
progress head on the point feature; its size fields mean what they mean in
:class:`~caster_dp3.config.DP3Config`, and the defaults are its CPU configuration.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from caster_core.model_runtime import check_device_name
from caster_core.specs import PluginConfig

__all__ = ["DP3PolicyConfig", "DP3ShortConfig", "POLICY_RUNTIME_FIELDS", "policy_fields_dump", "policy_fingerprint"]

POLICY_RUNTIME_FIELDS = frozenset({"device", "num_threads", "checkpoint_every", "progress_every", "ddim_steps", "done_progress"})
"""Fields that change how a policy runs or reports, not what it learns (left out of the
fingerprint saved files and checkpoints are matched by)."""


class DP3PolicyConfig(PluginConfig):
    """A DP3-style diffusion policy over whole demonstrations: the fused scene cloud in, the next
    ``horizon`` commanded TCP poses (in ``W``) and gripper commands out; defaults for a CPU."""

    # --- observation
    workspace_W: tuple[float, float, float, float, float, float] = Field(
        default=(0.1, 1.0, -0.55, 0.55, 0.005, 0.8),
        description="x_min, x_max, y_min, y_max, z_min, z_max (m, in W): the box whose points the policy sees (z_min above the "
                    "table top leaves the table out); training clouds and the closed-loop runner's are cropped alike.",
    )
    max_points: int = Field(default=8192, ge=1, description="At most this many fused points per observation (a seeded uniform subsample).")
    num_points: int = Field(default=512, ge=8, description="Points the encoder sees, chosen by farthest point sampling.")
    pool_factor: float = Field(
        default=2.0, ge=1.0,
        description="Training keeps pool_factor x num_points points per observation (farthest point sampling, once) and draws "
                    "num_points of them each time the observation is used.",
    )
    proprioception: bool = Field(
        default=False,
        description="Condition on the robot's TCP and gripper command (the observation's tcp_W and grip) besides the cloud; "
                    "false, as DP3-LONG and DP3-SHORT run: the cloud alone.",
    )
    # --- network (as DP3Config)
    encoder_hidden: tuple[int, ...] = Field(default=(32, 64, 128), min_length=1, description="Widths of the per-point MLP before the max-pool.")
    encoder_dim: int = Field(default=64, ge=4, description="Size of the point-cloud feature after the max-pool.")
    step_embed_dim: int = Field(default=64, ge=4, description="Size of the diffusion-step embedding.")
    channels: tuple[int, ...] = Field(default=(32, 64, 128), min_length=1, description="Channels of the 1-D U-Net's levels.")
    kernel_size: int = Field(default=5, ge=1, description="The U-Net's convolution kernel (odd).")
    groups: int = Field(default=8, ge=1, description="Groups of the GroupNorm layers; must divide every channel count.")
    horizon: int = Field(default=16, ge=2, description="H: the frames of targets predicted per step (one row per frame of the clock).")
    progress_hidden: int = Field(default=64, ge=4, description="Width of the progress head (an MLP on the point feature).")
    progress_weight: float = Field(default=1.0, ge=0, description="Weight of the progress head's squared error next to the diffusion loss.")
    # --- diffusion
    train_timesteps: int = Field(default=1000, ge=2, description="Diffusion steps of the training (DDPM) chain.")
    beta_min: float = Field(default=1e-4, gt=0, lt=1, description="Lower clip of the squared-cosine betas.")
    beta_max: float = Field(default=0.02, gt=0, lt=1, description="Upper clip of the squared-cosine betas.")
    prediction: Literal["epsilon", "sample"] = Field(default="sample", description="What the denoiser outputs: the noise or the clean rows.")
    ddim_steps: int = Field(default=10, ge=1, description="Denoising steps when acting (DDIM, deterministic given the initial noise).")
    clip_sample: float | None = Field(default=1.0, gt=0, description="Clip each step's clean estimate to [-clip, clip] (normalised); null = no clip.")
    # --- training
    iterations: int = Field(default=20_000, ge=1, description="Optimiser steps.")
    batch_size: int = Field(default=64, ge=1, description="Observations per step.")
    lr: float = Field(default=1e-3, gt=0, description="AdamW learning rate after the warm-up, then cosine decay to 0.")
    adam_betas: tuple[float, float] = Field(default=(0.95, 0.999), description="AdamW betas.")
    weight_decay: float = Field(default=1e-6, ge=0, description="AdamW weight decay.")
    warmup_iterations: int = Field(default=200, ge=0, description="Linear learning-rate warm-up steps.")
    ema_power: float = Field(default=0.75, gt=0, description="Moving-average decay min(ema_max_decay, 1 - (1 + step)^-ema_power).")
    ema_max_decay: float = Field(default=0.9999, ge=0, lt=1, description="Upper bound of the moving average's decay; 0 = no average.")
    # --- acting
    done_progress: float = Field(
        default=0.95, gt=0, le=1,
        description="The step is done once the progress head says this share of the demonstration's motion is behind it.",
    )
    # --- runtime
    device: str = Field(default="auto", description="Torch device: auto (cuda when available, else cpu), cpu, cuda or cuda:N.")
    num_threads: int | None = Field(default=None, ge=1, description="Torch CPU threads while fitting and acting; null = torch's setting.")
    checkpoint_every: int = Field(default=1000, ge=1, description="Write a checkpoint every this many steps (and at the end).")
    progress_every: int = Field(default=100, ge=1, description="Call the progress callback every this many steps (and at the end).")

    @field_validator("device")
    @classmethod
    def _device_known(cls, value: str) -> str:
        return check_device_name(value)

    @field_validator("kernel_size")
    @classmethod
    def _odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError(f"kernel_size must be odd, got {value}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> DP3PolicyConfig:
        bad = [c for c in self.channels if c % self.groups]
        if bad:
            raise ValueError(f"groups {self.groups} must divide every channel count; {bad} are not multiples")
        if self.beta_min > self.beta_max:
            raise ValueError(f"beta_min {self.beta_min} is above beta_max {self.beta_max}")
        x0, x1, y0, y1, z0, z1 = self.workspace_W
        if not (x0 < x1 and y0 < y1 and z0 < z1):
            raise ValueError(f"workspace_W must be x_min < x_max, y_min < y_max, z_min < z_max, got {self.workspace_W}")
        return self


class DP3ShortConfig(DP3PolicyConfig):
    """DP3-SHORT: one such policy per learned skill, each with a progress head that ends it."""

    iterations: int = Field(default=3_000, ge=1, description="Optimiser steps per skill (on the mug tree each skill has about a sixth of the observations).")
    temporal_segmenter: str = Field(default="contact", description="The TemporalSegmenter plugin that cuts the demonstrations into skills.")
    min_examples: int = Field(default=1, ge=1, description="Skills with fewer demonstrated segments than this are not learned.")


def policy_fields_dump(config: DP3PolicyConfig) -> dict[str, Any]:
    """The fields that decide what a policy learns (JSON values), without :data:`POLICY_RUNTIME_FIELDS`."""
    data = config.model_dump(mode="json")
    return {k: v for k, v in sorted(data.items()) if k not in POLICY_RUNTIME_FIELDS}


def policy_fingerprint(config: DP3PolicyConfig) -> str:
    """A short hash of :func:`policy_fields_dump`."""
    return hashlib.sha256(json.dumps(policy_fields_dump(config), sort_keys=True).encode()).hexdigest()[:16]
