"""The diffusers image-to-video generators (``hunyuanvideo15``, ``wan22``, ``ltx2``, ``ltx``,
``cogvideox``): one class, a model card and a call adapter per model.

Per video (seed):

1. The observation ``rgb`` ``uint8 (H, W, 3)`` becomes the conditioning image: centre-cropped to
   the generation aspect and resized to the generation size ``(w, h)`` (the observation's aspect
   at ``target_area_px`` pixels, each side rounded down to the model's size multiple, at least one
   multiple). HunyuanVideo-1.5 gets the observation as it is and picks its own 480p bucket.
2. The pipeline (loaded once per generator, on first use) makes ``model_frames`` frames at
   ``model_fps`` from the prompt ``prompt_template.format(prompt=task.prompt)`` with noise from a
   ``torch.Generator`` seeded with ``seed`` (on the CPU, so a seed gives the same noise on any device).
3. :func:`caster_core.standardize.standardize_video` brings the clip onto the requested
   ``num_frames`` / ``fps`` (``time_mode``) and the observation's ``(W, H)``: centre crop to its
   aspect, then area (shrink) or linear (enlarge) resize. No depth (``Video.depth`` is ``None``).
"""

from __future__ import annotations

import math
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, ConfigError
from caster_core.specs import TaskSpec
from caster_core.standardize import center_crop_box, check_clock, standardize_video
from caster_core.types import Observation, Video
from caster_diffusers.loading import load_pipeline, locate_model, require_models_extra, resolve_device, resolve_dtype
from caster_diffusers.specs import DiffusersVideoConfig

__all__ = ["DiffusersVideoGenerator", "generation_size", "to_uint8_frames"]


def generation_size(observation_size: tuple[int, int], area_px: int, multiple: int) -> tuple[int, int]:
    """``(w, h)`` with the aspect of ``observation_size`` ``(W, H)``, about ``area_px`` pixels,
    each a multiple of ``multiple`` (rounded down, at least ``multiple``)."""
    width, height = observation_size
    aspect = height / width
    w = math.sqrt(area_px / aspect)
    h = math.sqrt(area_px * aspect)
    return max(multiple, int(w) // multiple * multiple), max(multiple, int(h) // multiple * multiple)


def to_uint8_frames(frames: Any) -> NDArray[np.uint8]:
    """A pipeline's ``np`` output (``float (1, N, h, w, 3)`` in [0, 1]) as ``uint8 (N, h, w, 3)``."""
    array = np.asarray(frames)
    if array.ndim == 5:
        array = array[0]
    if array.dtype == np.uint8:
        return array
    return np.clip(np.rint(array.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)


def _size_multiple(pipe: Any) -> int:
    """Spatial size multiple of a pipeline: VAE downsampling x transformer patch size."""
    vae_factor = getattr(pipe, "vae_scale_factor_spatial", None) or getattr(pipe, "vae_spatial_compression_ratio", 8)
    patch = getattr(pipe, "transformer_spatial_patch_size", None)
    if patch is None:
        patch = getattr(pipe.transformer.config, "patch_size", 1)
        patch = patch[-1] if isinstance(patch, (list, tuple)) else patch
    return int(vae_factor) * int(patch or 1)


def _is_out_of_memory(exc: BaseException) -> bool:
    import torch

    return isinstance(exc, torch.OutOfMemoryError) or "out of memory" in str(exc).lower()


class DiffusersVideoGenerator:
    """A VideoGenerator over one diffusers image-to-video pipeline (chosen by the config's class).

    Building checks the model folder and the device (errors name the folder or device); the
    weights are loaded on the first :meth:`generate` and reused for every later seed.
    """

    def __init__(self, config: DiffusersVideoConfig) -> None:
        self.config = config
        self.card = config.card()
        self.name = self.card.name
        require_models_extra(self.name)
        self.model_dir: Path = locate_model(config)
        self.device = resolve_device(config)
        self.dtype = resolve_dtype(config, self.device)
        self.settings = config.resolved()
        self._pipe: Any = None
        self._load_s: float | None = None

    @property
    def pipeline(self) -> Any:
        """The loaded diffusers pipeline (loaded on first access)."""
        if self._pipe is None:
            start = time.perf_counter()
            self._pipe = load_pipeline(self.config, self.model_dir, self.device, self.dtype)
            self._load_s = time.perf_counter() - start
        return self._pipe

    def generate(self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float) -> Video:
        check_clock(num_frames, fps)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise BadInputError(f"{self.name}: seed must be a whole number >= 0, got {seed!r}")
        import torch
        from PIL import Image

        pipe = self.pipeline
        rgb = np.asarray(observation.rgb)
        size = (int(rgb.shape[1]), int(rgb.shape[0]))
        gen_size: tuple[int, int] | None = None
        if self.settings["target_area_px"] is not None:
            multiple = math.lcm(_size_multiple(pipe), self.card.size_multiple)
            gen_size = generation_size(size, self.settings["target_area_px"], multiple)
            image_array, _ = standardize_video(rgb[None], 1.0, 1, 1.0, size=gen_size)
            image = Image.fromarray(image_array[0])
        else:
            image = Image.fromarray(rgb)
        prompt = self.config.prompt_template.format(prompt=task.prompt)
        kwargs = self._call_arguments(pipe, image, prompt, gen_size)
        kwargs["generator"] = torch.Generator(device="cpu").manual_seed(int(seed))
        start = time.perf_counter()
        try:
            output = pipe(**kwargs)
        except Exception as exc:
            if _is_out_of_memory(exc):
                if torch.cuda.is_available():
                    torch.cuda.empty_cache()
                raise ConfigError(
                    f"{self.name}: out of GPU memory generating seed {seed} ({self.settings['model_frames']} frames"
                    + (f" at {gen_size[0]}x{gen_size[1]})" if gen_size else ")"),
                    "save memory: cpu_offload: model (or sequential), vae_tiling: true, vae_slicing: true, "
                    "dtype: bfloat16, or fewer model_frames / a smaller target_area_px",
                ) from exc
            raise
        generate_s = time.perf_counter() - start
        frames = to_uint8_frames(output.frames)
        source_size = (int(frames.shape[2]), int(frames.shape[1]))
        out, _ = standardize_video(
            frames, self.settings["model_fps"], num_frames, fps, size=size, time_mode=self.config.time_mode
        )
        return Video(frames=out, fps=float(fps), provenance=self._provenance(seed, prompt, frames, source_size, size, num_frames, fps, generate_s))

    def _call_arguments(self, pipe: Any, image: Any, prompt: str, gen_size: tuple[int, int] | None) -> dict[str, Any]:
        settings, config = self.settings, self.config
        kwargs: dict[str, Any] = {
            "image": image,
            "prompt": prompt,
            "negative_prompt": config.negative_prompt,
            "num_frames": settings["model_frames"],
            "num_inference_steps": settings["num_inference_steps"],
            "output_type": "np",
        }
        if gen_size is not None:
            kwargs["width"], kwargs["height"] = gen_size
        if self.name == "hunyuanvideo15":
            # The Hunyuan 1.5 pipeline takes its guidance from its guider object, not an argument.
            if not math.isclose(getattr(pipe.guider, "guidance_scale", math.nan), settings["guidance_scale"]):
                pipe.guider = pipe.guider.new(guidance_scale=settings["guidance_scale"])
            return kwargs
        kwargs["guidance_scale"] = settings["guidance_scale"]
        if config.max_sequence_length is not None:
            kwargs["max_sequence_length"] = config.max_sequence_length
        if self.name == "wan22":
            if getattr(pipe, "transformer_2", None) is not None:
                second = config.guidance_scale_2  # type: ignore[attr-defined]
                kwargs["guidance_scale_2"] = settings["guidance_scale"] if second is None else second
        elif self.name == "ltx2":
            kwargs["frame_rate"] = float(settings["model_fps"])
            if config.distilled:  # type: ignore[attr-defined]
                from diffusers.pipelines.ltx2.utils import DISTILLED_SIGMA_VALUES

                kwargs["sigmas"] = list(DISTILLED_SIGMA_VALUES)
                kwargs["num_inference_steps"] = len(DISTILLED_SIGMA_VALUES)
                # The distilled model needs no guidance: one transformer pass per step.
                kwargs.update(stg_scale=0.0, modality_scale=1.0, audio_guidance_scale=1.0, audio_stg_scale=0.0, audio_modality_scale=1.0)
            if config.image_crf is not None:  # type: ignore[attr-defined]
                kwargs["image_crf"] = config.image_crf  # type: ignore[attr-defined]
        elif self.name == "ltx":
            kwargs["frame_rate"] = int(round(settings["model_fps"]))
        elif self.name == "cogvideox":
            kwargs["use_dynamic_cfg"] = config.use_dynamic_cfg  # type: ignore[attr-defined]
        return kwargs

    def _provenance(
        self, seed: int, prompt: str, frames: NDArray[np.uint8], source_size: tuple[int, int], size: tuple[int, int],
        num_frames: int, fps: float, generate_s: float,
    ) -> dict[str, Any]:
        settings = dict(self.settings)
        if self.name == "wan22":
            settings["guidance_scale_2"] = self.config.guidance_scale_2  # type: ignore[attr-defined]
            # the step fraction where the low-noise expert takes over, from the model folder
            settings["boundary_ratio"] = getattr(getattr(self._pipe, "config", None), "boundary_ratio", None)
        if self.name == "ltx2":
            settings["distilled"] = self.config.distilled  # type: ignore[attr-defined]
            settings["image_crf"] = self.config.image_crf  # type: ignore[attr-defined]
        if self.name == "cogvideox":
            settings["use_dynamic_cfg"] = self.config.use_dynamic_cfg  # type: ignore[attr-defined]
        provenance: dict[str, Any] = {
            "generator": self.name,
            "seed": int(seed),
            "prompt": prompt,
            "model": {
                "pipeline": self.card.pipeline_class,
                "source": str(self.config.model_path) if self.config.model_path is not None else (self.config.hub_id or self.card.hub_id),
                "folder": str(self.model_dir),
                "revision": self.config.revision,
            },
            "settings": {
                **settings,
                "prompt_template": self.config.prompt_template,
                "negative_prompt": self.config.negative_prompt,
                "device": self.device,
                "dtype": str(self.dtype).removeprefix("torch."),
                "cpu_offload": self.config.cpu_offload,
                "vae_tiling": self.config.vae_tiling,
                "vae_slicing": self.config.vae_slicing,
                "time_mode": self.config.time_mode,
                "max_sequence_length": self.config.max_sequence_length,
            },
            "source_num_frames": int(frames.shape[0]),
            "source_fps": float(self.settings["model_fps"]),
            "source_size": list(source_size),
            "crop": list(center_crop_box(source_size, size)),
            "num_frames": int(num_frames),
            "fps": float(fps),
            "size": list(size),
            "versions": {dist: _version(dist) for dist in ("diffusers", "transformers", "torch")},
        }
        if self.config.record_timings:
            provenance["timings_s"] = {"load": round(self._load_s or 0.0, 4), "generate": round(generate_s, 4)}
        return provenance


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None
