"""The ``dp3_diffusion`` config, shared by the skill sampler and the effect model. Light:
imports neither torch nor the implementation.

Two configurations (see docs/skill-models/dp3_diffusion.md):

- the defaults (``preset: cpu``): small enough that a 2-core CPU trains a skill in minutes and
  samples 32 trajectories in well under 2 s;
- ``preset: published``: the published DP3-style configuration (2048 points, a 128-d encoder,
  U-Net channels 128/256/512, DDIM 50 steps, AdamW 7e-5, ...), for a GPU. Fields set next to
  ``preset`` still override it. Fields marked "published preset" are this plugin's choice for
  that preset (step count, batch, augmentation chances, the effect MLP), not published numbers.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from caster_core.model_runtime import check_device_name
from caster_core.specs import PluginConfig

__all__ = ["DP3Config", "PUBLISHED", "RUNTIME_FIELDS", "model_fields_dump", "model_fingerprint"]

PUBLISHED: dict[str, Any] = {
    "num_points": 2048,
    "encoder_hidden": (64, 128, 256),
    "encoder_dim": 128,
    "step_embed_dim": 128,
    "channels": (128, 256, 512),
    "kernel_size": 5,
    "groups": 8,
    "effect_hidden": 512,
    "effect_blocks": 4,
    "prediction": "epsilon",
    "action_normalization": "column",
    "ddim_steps": 50,
    "beta_min": 1e-4,
    "beta_max": 0.02,
    "iterations": 60_000,
    "batch_size": 128,
    "lr": 7e-5,
    "adam_betas": (0.95, 0.999),
    "weight_decay": 1e-6,
    "warmup_iterations": 500,
    "anchor_probability": 1.0,
    "anchor_turn_deg": 10.0,
    "anchor_shift_m": 0.05,
    "moving_probability": 1.0,
    "moving_turn_deg": 36.0,
    "moving_shift_m": 0.05,
    "view_probability": 0.5,
}
"""What ``preset: published`` sets (every field it does not name keeps its default)."""

RUNTIME_FIELDS = frozenset({"preset", "device", "num_threads", "checkpoint_every", "progress_every", "inpaint_start", "ddim_steps"})
"""Fields that change how a model runs, samples or reports, not what it learns: they are left
out of the fingerprint that checkpoints and saved files are matched by."""


class DP3Config(PluginConfig):
    """A point-cloud-conditioned diffusion model per skill; defaults are the CPU configuration."""

    preset: Literal["cpu", "published"] = Field(
        default="cpu",
        description="cpu: the defaults below (a 2-core CPU trains and samples them); published: the published DP3-style sizes "
                    "and optimiser (every field marked 'published' below). Fields given next to it override it.",
    )
    # --- points and encoder
    num_points: int = Field(default=512, ge=8, description="Points the model sees, chosen by farthest point sampling (published: 2048).")
    pool_factor: float = Field(
        default=2.0, ge=1.0,
        description="Training keeps pool_factor x num_points points per example (farthest point sampling, once) and draws "
                    "num_points of those still visible after augmentation each time the example is used.",
    )
    encoder_hidden: tuple[int, ...] = Field(
        default=(32, 64, 128), min_length=1,
        description="Widths of the per-point MLP (Linear, LayerNorm, ReLU each) before the max-pool (published: 64, 128, 256).",
    )
    encoder_dim: int = Field(default=64, ge=4, description="Size of the point-cloud feature after the max-pool (published: 128).")
    # --- the action denoiser (skill sampler)
    step_embed_dim: int = Field(default=64, ge=4, description="Size of the diffusion-step embedding (published: 128).")
    channels: tuple[int, ...] = Field(
        default=(32, 64, 128), min_length=1,
        description="Skill sampler: channels of the 1-D U-Net's levels; the sequence halves between levels (published: 128, 256, 512).",
    )
    kernel_size: int = Field(default=5, ge=1, description="Skill sampler: the U-Net's convolution kernel (odd) (published: 5).")
    groups: int = Field(default=8, ge=1, description="Groups of the GroupNorm layers; must divide every channel count (published: 8).")
    # --- the effect denoiser
    effect_hidden: int = Field(default=256, ge=8, description="Effect model: width of the residual MLP denoiser (published preset: 512).")
    effect_blocks: int = Field(default=3, ge=1, description="Effect model: FiLM-conditioned residual blocks of the denoiser (published preset: 4).")
    effect_origin: Literal["anchor", "centroid"] = Field(
        default="centroid",
        description="Effect model: what an entity's learned translation is: anchor, the motion's translation in A (a turn about "
                    "A's origin); centroid, where the motion takes the centroid of the entity's start points (a turn error "
                    "then turns the entity in place instead of swinging it about the anchor's origin). Rows in and out are "
                    "motions in A either way.",
    )
    # --- diffusion
    train_timesteps: int = Field(
        default=1000, ge=2,
        description="Diffusion steps of the training (DDPM) chain; with betas capped at beta_max 0.02, 1000 steps bring the last "
                    "step near pure noise (alpha_bar 0.003; 100 steps would leave 0.19).",
    )
    beta_min: float = Field(default=1e-4, gt=0, lt=1, description="Lower clip of the squared-cosine betas (published: 1e-4).")
    beta_max: float = Field(default=0.02, gt=0, lt=1, description="Upper clip of the squared-cosine betas (published: 0.02).")
    prediction: Literal["epsilon", "sample"] = Field(
        default="sample",
        description="What the denoiser is trained to output: epsilon (the noise; DDPM's parameterisation) or sample (the "
                    "clean rows, which a tiny model learns in far fewer steps) (published: epsilon).",
    )
    action_normalization: Literal["column", "step"] = Field(
        default="step",
        description="Skill sampler: min-max the action rows per column over every row (column), or per row index and column "
                    "(step), so that rows every example shares in the anchor frame (a grasp, a hang) span a range of their own "
                    "and come back to the demonstrated precision (published: column).",
    )
    ddim_steps: int = Field(default=10, ge=1, description="Denoising steps when sampling (DDIM, deterministic given the initial noise) (published: 50).")
    inpaint_start: bool = Field(
        default=True,
        description="Skill sampler: pin every sample's first action row to the query's start row while denoising, for skills "
                    "whose training examples all begin at their start row (SkillExample's rows do: evenly over the segment, "
                    "the first at its start); trajectories then begin where the robot is. The leading rows every example reaches by "
                    "the same move from its start (waiting while the gripper closes, a straight lift) get their pose the same way: "
                    "that move from the query's start. A start outside the training range is shown to the denoiser clipped to "
                    "clip_sample, and the sample holds the exact rows. Sampling only: not part of what is learned.",
    )
    clip_sample: float | None = Field(
        default=1.0, gt=0,
        description="Clip each step's predicted clean sample to [-clip, clip] in the normalised space ([-1, 1] spans the "
                    "training data); null = no clip.",
    )
    # --- training
    iterations: int = Field(default=1000, ge=1, description="Optimiser steps per skill (published preset: 60000, a GPU budget).")
    batch_size: int = Field(default=32, ge=1, description="Examples per step, each freshly augmented (published preset: 128).")
    lr: float = Field(default=1e-3, gt=0, description="AdamW learning rate, reached after the warm-up, then cosine decay to 0 (published: 7e-5).")
    adam_betas: tuple[float, float] = Field(default=(0.95, 0.999), description="AdamW betas (published: 0.95, 0.999).")
    weight_decay: float = Field(default=1e-6, ge=0, description="AdamW weight decay (published: 1e-6).")
    warmup_iterations: int = Field(default=100, ge=0, description="Linear learning-rate warm-up steps (published preset: 500).")
    ema_power: float = Field(
        default=0.75, gt=0,
        description="The sampling weights are an exponential moving average with decay min(ema_max_decay, 1 - (1 + step)^-ema_power).",
    )
    ema_max_decay: float = Field(default=0.9999, ge=0, lt=1, description="Upper bound of the moving average's decay; 0 = no average.")
    normalization_draws: int = Field(
        default=4, ge=0,
        description="Augmented copies per example added to the data the per-skill min-max normalisation is computed from, "
                    "so augmented rows stay within [-1, 1].",
    )
    # --- augmentation in the anchor frame
    anchor_probability: float = Field(
        default=0.0, ge=0, le=1,
        description="Chance per example of turning and shifting everything in A (points, start, actions, effects) (published preset: 1.0).",
    )
    anchor_turn_deg: float = Field(default=10.0, ge=0, description="That turn about A's z: uniform in +-this (degrees) (published: 10).")
    anchor_shift_m: float = Field(default=0.05, ge=0, description="That shift: uniform in +-this per axis (m) (published: 0.05).")
    moving_object: Literal["auto", "always", "never"] = Field(
        default="always",
        description="Move the non-anchor entities: auto = only for skills in whose every example they move with the TCP (held), "
                    "always, or never. The start row moves with them; the actions are warped from that move at the first "
                    "row to none at the last.",
    )
    moving_probability: float = Field(default=1.0, ge=0, le=1, description="Chance per example of that move (published preset: 1.0).")
    moving_workspace_xy_m: tuple[float, float, float, float] | None = Field(
        default=None,
        description="xmin, xmax, ymin, ymax in A: the moved entities' centroid goes to a uniform xy in this box before the "
                    "shift; null = it keeps its xy.",
    )
    moving_settle: Literal["last_row", "shared_rows"] = Field(
        default="shared_rows",
        description="Where the moving-object warp of the action rows has faded to none: at the last row, or at the first of the "
                    "rows every example of the skill shares (positions within moving_settle_tolerance_m; the last row when none "
                    "is shared), so a pose the demonstrations agree on (lined up with a peg, over a grasp) and what follows it "
                    "stay where they put them.",
    )
    moving_settle_tolerance_m: float = Field(default=0.01, gt=0, description="moving_settle shared_rows: how close (m, per axis) the examples' positions must be for a row to count as shared.")
    moving_turn_deg: float = Field(
        default=0.0, ge=0,
        description="The moved entities' turn about A's z through their centroid: uniform in +-this (degrees) (published: 36). "
                    "0 by default: A's z is the vertical only for some anchors (a peg's runs along the peg).",
    )
    moving_shift_m: float = Field(default=0.1, ge=0, description="Their shift: uniform in +-this per axis (m) (published: 0.05).")
    held_tolerance_m: float = Field(
        default=0.02, gt=0,
        description="moving_object auto: how close (m) the TCP's motion must carry each non-anchor entity's centroid to where its "
                    "effect puts it, in every example, for the entity to count as held.",
    )
    view_probability: float = Field(
        default=0.0, ge=0, le=1,
        description="Chance per example of keeping only the points a random virtual camera sees (z-buffer) (published preset: 0.5).",
    )
    view_elevation_deg: tuple[float, float] = Field(default=(20.0, 70.0), description="That camera's elevation above A's xy plane: uniform in this range (degrees).")
    view_distance_m: float = Field(default=1.0, gt=0, description="That camera's distance from the points' centroid (m).")
    view_pixel_m: float = Field(default=0.012, gt=0, description="Its pixel size at the centroid's distance (m): points in one pixel occlude each other.")
    view_depth_tolerance_m: float = Field(default=0.02, gt=0, description="A point is seen when it is at most this far (m) behind the nearest point of its pixel.")
    # --- runtime
    device: str = Field(default="auto", description="Torch device: auto (cuda when available, else cpu), cpu, cuda or cuda:N.")
    num_threads: int | None = Field(default=None, ge=1, description="Torch CPU threads while fitting and sampling; null = torch's setting.")
    checkpoint_every: int = Field(default=500, ge=1, description="Write a skill's checkpoint every this many steps (and at its end).")
    progress_every: int = Field(default=50, ge=1, description="Call the progress callback every this many steps (and at a skill's end).")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset") == "published":
            return {**PUBLISHED, **data}
        return data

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
    def _consistent(self) -> DP3Config:
        bad = [c for c in self.channels if c % self.groups]
        if bad:
            raise ValueError(f"groups {self.groups} must divide every channel count; {bad} are not multiples")
        if self.beta_min > self.beta_max:
            raise ValueError(f"beta_min {self.beta_min} is above beta_max {self.beta_max}")
        low, high = self.view_elevation_deg
        if not 0 < low <= high < 90:
            raise ValueError(f"view_elevation_deg must be 0 < low <= high < 90, got {self.view_elevation_deg}")
        if self.moving_workspace_xy_m is not None:
            x0, x1, y0, y1 = self.moving_workspace_xy_m
            if not (x0 <= x1 and y0 <= y1):
                raise ValueError(f"moving_workspace_xy_m must be xmin <= xmax, ymin <= ymax, got {self.moving_workspace_xy_m}")
        return self


def model_fields_dump(config: DP3Config) -> dict[str, Any]:
    """The fields that decide what a model learns (JSON values), without :data:`RUNTIME_FIELDS`."""
    data = config.model_dump(mode="json")
    return {k: v for k, v in sorted(data.items()) if k not in RUNTIME_FIELDS}


def model_fingerprint(config: DP3Config) -> str:
    """A short hash of :func:`model_fields_dump`."""
    return hashlib.sha256(json.dumps(model_fields_dump(config), sort_keys=True).encode()).hexdigest()[:16]
