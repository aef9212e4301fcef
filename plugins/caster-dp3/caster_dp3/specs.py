"""Specs of the ``dp3_diffusion`` skill sampler and effect model. Light: imports neither torch
nor the implementation, so listing, schemas and ``caster pipeline validate`` work without the
extra.

Config block (both kinds take the same one)::

    {plugin: dp3_diffusion}                      # the CPU configuration
    {plugin: dp3_diffusion, preset: published}   # the published sizes, for a GPU
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from caster_core.plugin import Kind, PluginSpec
from caster_dp3.config import DP3Config
from caster_dp3.policy_config import DP3PolicyConfig, DP3ShortConfig

__all__ = ["CHECK_CONFIG", "DP3_EFFECT_MODEL", "DP3_POLICY", "DP3_SHORT", "DP3_SKILL_SAMPLER", "INSTALL", "POLICY_CHECK_CONFIG", "check_config",
           "policy_check_config", "short_check_config"]

INSTALL = "pip install -e 'plugins/caster-dp3[models]'"

CHECK_CONFIG: dict[str, Any] = {
    "num_points": 64,
    "pool_factor": 1.0,
    "encoder_hidden": (32, 64),
    "encoder_dim": 32,
    "step_embed_dim": 16,
    "channels": (32,),
    "effect_hidden": 64,
    "effect_blocks": 2,
    "train_timesteps": 100,
    "beta_max": 0.2,
    "prediction": "sample",
    "ddim_steps": 8,
    "iterations": 300,
    "batch_size": 16,
    "lr": 3e-3,
    "warmup_iterations": 10,
    "ema_max_decay": 0.0,
    "normalization_draws": 0,
    "anchor_probability": 0.0,
    "moving_probability": 0.0,
    "view_probability": 0.0,
    "device": "cpu",
    "num_threads": 1,
    "checkpoint_every": 1000,
}
"""A tiny, fast configuration for the contract checks: a one-level U-Net of 32 channels, 300
steps per skill, the denoiser predicting the clean rows (a tiny model learns those in a few
hundred steps; the noise takes thousands), no augmentation, no moving average, a 100-step
chain whose betas reach 0.2 (so it ends near pure noise), one torch thread (tiny kernels run
faster on one). A fit of the two fixture skills takes a few seconds on a 2-core CPU."""


def check_config(folder: Path) -> dict[str, Any]:
    """The contract-check config: :data:`CHECK_CONFIG` (``folder`` is not needed)."""
    return dict(CHECK_CONFIG)


_SUMMARY = "per skill, a DP3-style diffusion model conditioned on the entities' point cloud (max-pooled per-point MLP) and the start row"

DP3_SKILL_SAMPLER = PluginSpec(
    kind=Kind.SKILL_SAMPLER,
    name="dp3_diffusion",
    factory="caster_dp3.sampler:DP3SkillSampler",
    config=DP3Config,
    summary=f"Samples H x 10 action trajectories: {_SUMMARY}, a 1-D conditional U-Net, DDIM sampling.",
    install_hint=INSTALL,
    check_config=check_config,
)
"""The ``dp3_diffusion`` skill sampler."""

DP3_EFFECT_MODEL = PluginSpec(
    kind=Kind.EFFECT_MODEL,
    name="dp3_diffusion",
    factory="caster_dp3.effects:DP3EffectModel",
    config=DP3Config,
    summary=f"Predicts E x 9 effect rows: {_SUMMARY}, a FiLM residual MLP denoiser, DDIM sampling.",
    install_hint=INSTALL,
    check_config=check_config,
)
"""The ``dp3_diffusion`` effect model."""

POLICY_CHECK_CONFIG: dict[str, Any] = {
    "num_points": 64,
    "pool_factor": 1.0,
    "encoder_hidden": (32, 64),
    "encoder_dim": 32,
    "step_embed_dim": 16,
    "channels": (32,),
    "horizon": 8,
    "progress_hidden": 16,
    "train_timesteps": 100,
    "beta_max": 0.2,
    "prediction": "sample",
    "ddim_steps": 8,
    "iterations": 300,
    "batch_size": 32,
    "lr": 3e-3,
    "warmup_iterations": 10,
    "ema_max_decay": 0.0,
    "device": "cpu",
    "num_threads": 1,
    "checkpoint_every": 1000,
}
"""A tiny, fast policy for the contract checks (as :data:`CHECK_CONFIG` for the skill models):
a one-level U-Net of 32 channels over 8 rows, 300 steps of 32 observations, the denoiser
predicting the clean rows, no moving average, one torch thread. Its first targets on the
carried block's frames lie 2-4 cm from the demonstrated ones (the check allows 5)."""


def policy_check_config(folder: Path) -> dict[str, Any]:
    """The policies' contract-check config: :data:`POLICY_CHECK_CONFIG`."""
    return dict(POLICY_CHECK_CONFIG)


DP3_POLICY = PluginSpec(
    kind=Kind.POLICY,
    name="dp3_policy",
    factory="caster_dp3.policy:DP3Policy",
    config=DP3PolicyConfig,
    summary="DP3-LONG: one point-cloud diffusion policy over whole demonstrations (fused scene cloud in, the next H "
            "commanded TCP poses and gripper out, a progress head), no proprioception.",
    install_hint=INSTALL,
    check_config=policy_check_config,
)
"""The ``dp3_policy`` closed-loop policy (DP3-LONG)."""

def short_check_config(folder: Path) -> dict[str, Any]:
    """DP3-SHORT's contract-check config: :data:`POLICY_CHECK_CONFIG` with 150 steps per skill
    (two skills in the fixture; the place skill's first targets on the carried block's frames
    then lie 0.5-4 cm from the demonstrated ones)."""
    return {**POLICY_CHECK_CONFIG, "iterations": 150}


DP3_SHORT = PluginSpec(
    kind=Kind.POLICY,
    name="dp3_short",
    factory="caster_dp3.policy:DP3ShortPolicy",
    config=DP3ShortConfig,
    capabilities=frozenset({"skills"}),
    summary="DP3-SHORT: one point-cloud diffusion policy per learned skill (segments from a TemporalSegmenter), each with "
            "a progress head that ends it; the skills run in the order reset gives.",
    install_hint=INSTALL,
    check_config=short_check_config,
)
"""The ``dp3_short`` closed-loop policy (DP3-SHORT)."""
