"""Configs and specs of the diffusers image-to-video generators. Light: imports neither torch nor
diffusers, so listing, schemas and ``caster pipeline validate`` work without the ``models`` extra.

Pipeline stage block::

    video_generator:
      plugin: wan22
      model_path: /models/Wan2.2-I2V-A14B-Diffusers
      cpu_offload: model
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from caster_core.model_runtime import check_device_name
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig
from caster_core.standardize import TimeMode

__all__ = [
    "MODELS",
    "ModelCard",
    "DiffusersVideoConfig",
    "HunyuanVideo15Config",
    "Wan22Config",
    "LTX2Config",
    "LTXConfig",
    "CogVideoXConfig",
    "HUNYUANVIDEO15",
    "WAN22",
    "LTX2",
    "LTX",
    "COGVIDEOX",
    "SPECS",
    "INSTALL",
]

INSTALL = "pip install -e 'plugins/caster-diffusers[models]'"
"""How to install the heavy dependencies (torch, diffusers, transformers, ...) of these plugins."""


@dataclass(frozen=True)
class ModelCard:
    """What one model needs and does by default.

    ``frames_rule`` ``(k, r)``: the model generates ``N`` frames with ``N % k == r``.
    ``target_area_px`` is the pixel budget of a generated frame (``None``: the pipeline picks
    its own size from the image, as HunyuanVideo-1.5 does). ``size_multiple``: the least multiple
    of the frame sides the pipeline accepts (besides its VAE factor times patch size).
    """

    name: str
    pipeline_class: str
    hub_id: str
    num_inference_steps: int
    guidance_scale: float
    num_frames: int
    fps: float
    frames_rule: tuple[int, int]
    target_area_px: int | None
    summary: str
    size_multiple: int = 1


MODELS: dict[str, ModelCard] = {
    card.name: card
    for card in (
        ModelCard(
            "hunyuanvideo15", "HunyuanVideo15ImageToVideoPipeline",
            "hunyuanvideo-community/HunyuanVideo-1.5-Diffusers-480p_i2v_step_distilled",
            num_inference_steps=8, guidance_scale=1.0, num_frames=121, fps=24.0, frames_rule=(4, 1), target_area_px=None,
            summary="HunyuanVideo-1.5 480p image-to-video, step-distilled (8 steps, guidance 1 on its guider), via diffusers.",
        ),
        ModelCard(
            "wan22", "WanImageToVideoPipeline", "Wan-AI/Wan2.2-I2V-A14B-Diffusers",
            num_inference_steps=40, guidance_scale=3.5, num_frames=81, fps=16.0, frames_rule=(4, 1), target_area_px=480 * 832,
            summary="Wan 2.2 I2V-A14B (two experts: high-noise and low-noise transformers) image-to-video via diffusers.",
        ),
        ModelCard(
            "ltx2", "LTX2ImageToVideoPipeline", "diffusers/LTX-2.3-Distilled-Diffusers",
            num_inference_steps=8, guidance_scale=1.0, num_frames=121, fps=24.0, frames_rule=(8, 1), target_area_px=512 * 768,
            summary="LTX-2.3 distilled image-to-video (distilled sigmas, 8 steps; the audio track is dropped) via diffusers.",
            size_multiple=32,
        ),
        ModelCard(
            "ltx", "LTXImageToVideoPipeline", "Lightricks/LTX-Video-0.9.7-distilled",
            num_inference_steps=8, guidance_scale=1.0, num_frames=121, fps=24.0, frames_rule=(8, 1), target_area_px=512 * 704,
            summary="LTX-Video 0.9 image-to-video via diffusers.", size_multiple=32,
        ),
        ModelCard(
            "cogvideox", "CogVideoXImageToVideoPipeline", "zai-org/CogVideoX1.5-5B-I2V",
            num_inference_steps=50, guidance_scale=6.0, num_frames=81, fps=16.0, frames_rule=(4, 1), target_area_px=768 * 1024,
            summary="CogVideoX1.5-5B-I2V image-to-video (dynamic classifier-free guidance) via diffusers.",
        ),
    )
}
"""Plugin name -> model card."""



class DiffusersVideoConfig(PluginConfig):
    """Where the model is, how it runs, and how its clip is brought onto the pipeline clock.

    Fields left ``null`` take the model's own default (its card in ``caster_diffusers.specs.MODELS``,
    recorded in each video's provenance).
    """

    model_path: Path | None = Field(
        default=None,
        description=(
            "Local folder of the model in diffusers layout (model_index.json and one subfolder per component). "
            "Relative paths are resolved against the pipeline spec's folder. null = the hub id, read from the local "
            "Hugging Face cache (downloaded only with allow_download)."
        ),
    )
    hub_id: str | None = Field(default=None, description="Hugging Face hub id used when model_path is null; null = the model's default id.")
    revision: str | None = Field(default=None, description="Hub revision (branch, tag or commit) of hub_id.")
    allow_download: bool = Field(
        default=False, description="Let a hub id download when it is not in the local cache (only on a machine that reaches the hub)."
    )
    device: str = Field(default="auto", description="Torch device: auto (cuda when available, else cpu), cpu, cuda or cuda:N.")
    dtype: Literal["auto", "bfloat16", "float16", "float32"] = Field(
        default="auto", description="Weights and compute dtype: auto = bfloat16 on CUDA, float32 on CPU."
    )
    cpu_offload: Literal["none", "model", "sequential"] = Field(
        default="none",
        description=(
            "Memory saver: model = keep each component on the CPU until it runs (accelerate; moderate slowdown); "
            "sequential = move single layers (least GPU memory, much slower); none = everything on the device."
        ),
    )
    vae_tiling: bool = Field(default=False, description="Memory saver: decode the video in spatial tiles.")
    vae_slicing: bool = Field(default=False, description="Memory saver: decode one batch item at a time.")
    num_inference_steps: int | None = Field(default=None, ge=1, description="Denoising steps; null = the model's default.")
    guidance_scale: float | None = Field(default=None, ge=0, description="Classifier-free guidance scale; null = the model's default (1 = off).")
    negative_prompt: str | None = Field(default=None, description="Negative prompt; null = none (the pipeline's default).")
    prompt_template: str = Field(
        default="{prompt}", description="Text sent to the model; {prompt} is replaced by the task prompt (e.g. '{prompt}, realistic, static camera')."
    )
    max_sequence_length: int | None = Field(
        default=None, ge=1, description="Most prompt tokens the text encoder sees; null = the pipeline's default (HunyuanVideo-1.5: fixed)."
    )
    model_frames: int | None = Field(
        default=None, ge=1, description="Frames the model generates (its own rule, e.g. 4k+1); null = the model's default."
    )
    model_fps: float | None = Field(default=None, gt=0, description="Frame rate (frames/s) of the generated clip; null = the model's default.")
    target_area_px: int | None = Field(
        default=None, ge=64,
        description=(
            "Pixel budget of a generated frame: the size is the observation's aspect at this area, rounded down to the "
            "model's size multiple. null = the model's default (HunyuanVideo-1.5 picks its own bucket)."
        ),
    )
    time_mode: TimeMode = Field(
        default="stretch", description="How the generated clip meets the pipeline clock: stretch (whole clip over the duration) or real_time."
    )
    record_timings: bool = Field(
        default=True, description="Put load and generation seconds in the provenance (false: provenance is identical for identical videos)."
    )

    @field_validator("device")
    @classmethod
    def _device_known(cls, value: str) -> str:
        return check_device_name(value)

    @field_validator("prompt_template")
    @classmethod
    def _template_has_prompt(cls, value: str) -> str:
        if "{prompt}" not in value:
            raise ValueError("prompt_template must contain {prompt}")
        return value

    @model_validator(mode="after")
    def _frames_follow_rule(self) -> DiffusersVideoConfig:
        card = self.card()
        if self.model_frames is not None:
            k, r = card.frames_rule
            if self.model_frames % k != r:
                near = self.model_frames - (self.model_frames - r) % k
                raise ValueError(
                    f"model_frames {self.model_frames}: {card.name} generates {k}k+{r} frames; use e.g. {max(near, r or k)} or {near + k}"
                )
        return self

    MODEL: ClassVar[str] = ""

    @classmethod
    def card(cls) -> ModelCard:
        """The model card of this config's plugin."""
        return MODELS[cls.MODEL]

    def resolved(self) -> dict[str, Any]:
        """The settings the generator uses, with model defaults filled in."""
        card = self.card()
        return {
            "num_inference_steps": self.num_inference_steps or card.num_inference_steps,
            "guidance_scale": card.guidance_scale if self.guidance_scale is None else self.guidance_scale,
            "model_frames": self.model_frames or card.num_frames,
            "model_fps": self.model_fps or card.fps,
            "target_area_px": self.target_area_px or card.target_area_px,
        }


class HunyuanVideo15Config(DiffusersVideoConfig):
    """HunyuanVideo-1.5 image-to-video. Guidance is set on the pipeline's guider (the step-distilled
    model runs without classifier-free guidance: 1.0); the pipeline picks the frame size itself
    from the image's aspect (its 480p buckets), so ``target_area_px`` must stay null."""

    MODEL: ClassVar[str] = "hunyuanvideo15"

    @model_validator(mode="after")
    def _no_target_area(self) -> HunyuanVideo15Config:
        if self.target_area_px is not None:
            raise ValueError("target_area_px: HunyuanVideo-1.5 chooses its own frame size (480p buckets); leave it null")
        return self


class Wan22Config(DiffusersVideoConfig):
    """Wan 2.2 I2V-A14B: a high-noise expert (``transformer``) for the early steps and a low-noise
    expert (``transformer_2``) after the folder's ``boundary_ratio``; each has its guidance."""

    MODEL: ClassVar[str] = "wan22"

    guidance_scale_2: float | None = Field(
        default=None, ge=0, description="Guidance of the low-noise expert (transformer_2); null = the model's default (3.5)."
    )


class LTX2Config(DiffusersVideoConfig):
    """LTX-2 image-to-video. ``distilled`` uses the distilled checkpoint's fixed sigma schedule
    (8 steps) with every guidance off (text, spatio-temporal, modality, audio: one transformer
    pass per step); otherwise the pipeline's guidance with 30 steps and guidance 3 by default.
    The audio the model also makes is dropped."""

    MODEL: ClassVar[str] = "ltx2"

    distilled: bool = Field(
        default=True,
        description="Use the distilled sigma schedule (diffusers' DISTILLED_SIGMA_VALUES, 8 steps); false = the scheduler's own schedule.",
    )
    image_crf: int | None = Field(
        default=None, ge=0, le=51,
        description="H.264 CRF applied to the conditioning image as in training (PyAV); 0 = off; null = the pipeline's default.",
    )

    def resolved(self) -> dict[str, Any]:
        settings = super().resolved()
        if not self.distilled:
            settings["num_inference_steps"] = self.num_inference_steps or 30
            settings["guidance_scale"] = 3.0 if self.guidance_scale is None else self.guidance_scale
        return settings

    @model_validator(mode="after")
    def _distilled_steps(self) -> LTX2Config:
        if self.distilled and self.num_inference_steps is not None and self.num_inference_steps != 8:
            raise ValueError("num_inference_steps: the distilled schedule has 8 steps; leave it null or set distilled: false")
        return self


class LTXConfig(DiffusersVideoConfig):
    """LTX-Video 0.9 image-to-video."""

    MODEL: ClassVar[str] = "ltx"


class CogVideoXConfig(DiffusersVideoConfig):
    """CogVideoX1.5-5B-I2V image-to-video."""

    MODEL: ClassVar[str] = "cogvideox"

    use_dynamic_cfg: bool = Field(default=True, description="Dynamic classifier-free guidance (the schedule CogVideoX recommends).")


def tiny_check_config(name: str, folder: Path) -> dict[str, Any]:
    """Contract-check config of plugin ``name``: a tiny random pipeline written into ``folder``,
    run on the CPU for 2 steps at a small size."""
    from caster_diffusers.tiny import TINY_SETTINGS, copy_tiny_pipeline

    copy_tiny_pipeline(name, folder / name)
    return {"model_path": str(folder / name), "device": "cpu", "record_timings": False, **TINY_SETTINGS[name]}


def _spec(config: type[DiffusersVideoConfig]) -> PluginSpec:
    card = config.card()
    return PluginSpec(
        kind=Kind.VIDEO_GENERATOR,
        name=card.name,
        factory="caster_diffusers.generator:DiffusersVideoGenerator",
        config=config,
        summary=card.summary,
        install_hint=INSTALL,
        check_config=lambda folder, _name=card.name: tiny_check_config(_name, folder),
    )


HUNYUANVIDEO15 = _spec(HunyuanVideo15Config)
WAN22 = _spec(Wan22Config)
LTX2 = _spec(LTX2Config)
LTX = _spec(LTXConfig)
COGVIDEOX = _spec(CogVideoXConfig)
SPECS = (HUNYUANVIDEO15, WAN22, LTX2, LTX, COGVIDEOX)
