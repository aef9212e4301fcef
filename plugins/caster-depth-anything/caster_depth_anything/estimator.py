"""The ``depth_anything`` DepthEstimator: transformers' Depth Anything models, frame by frame.

Each frame ``uint8 (H, W, 3)`` goes through the model's image processor (resized, aspect kept,
sides a multiple of 14) and the model; the prediction is resized back to ``(H, W)`` bilinearly.

- Relative models (``depth_estimation_type: relative``, e.g. Depth-Anything-V2-Small) predict an
  affine-invariant *disparity* ``d`` (larger = nearer). The estimate is ``m / d``, with ``m`` the
  median disparity of the whole clip: depth up to one scale for the clip (exact if the model's
  disparity shift is zero, close otherwise), which grows with distance as the tracker's per-clip
  affine alignment ``observed ~ a * depth + b`` needs. Pixels with ``d < min_disparity_ratio * m``
  (sky, far background) are unknown (0).
- Metric models (``metric``, e.g. Depth-Anything-V2-Metric-Indoor) predict metres; returned as is.

Result: ``float32 (T, H, W)``, finite, ``>= 0``. Same video, same depth (no sampling).
``depth_kind`` (``metric`` for a metric model, else ``relative``) tells the pipeline runner how
to store it (:mod:`caster_core.depthfile`: uint16 mm or float16).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import MissingFileError
from caster_core.model_runtime import require_modules, resolve_device, resolve_dtype
from caster_core.types import Video
from caster_depth_anything.specs import INSTALL, DepthAnythingConfig

__all__ = ["DepthAnythingEstimator", "disparity_to_relative_depth"]

NAME = "depth_anything"


def disparity_to_relative_depth(disparity: NDArray[np.floating], min_ratio: float) -> NDArray[np.float32]:
    """``median(d) / d`` over a clip's disparity ``(T, H, W)``; 0 where ``d < min_ratio * median``."""
    disparity = np.nan_to_num(np.asarray(disparity, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    positive = disparity[disparity > 0]
    if positive.size == 0:
        return np.zeros(disparity.shape, dtype=np.float32)
    median = float(np.median(positive))
    valid = disparity >= min_ratio * median
    depth = np.zeros(disparity.shape, dtype=np.float64)
    depth[valid] = median / disparity[valid]
    return depth.astype(np.float32)


def _hint(folder: Path | str) -> str:
    return (
        "download a Depth Anything model on a machine that reaches the hub, e.g. "
        f"`hf download depth-anything/Depth-Anything-V2-Small-hf --local-dir {folder}`, then set model_path"
    )


def check_model_folder(folder: Path) -> dict[str, Any]:
    """Check ``folder`` holds a Depth Anything model; returns its config. Raises MissingFileError."""
    who = f"{NAME}: model folder {folder}"
    if not folder.is_dir():
        raise MissingFileError(f"{who} does not exist", _hint(folder))
    missing = [name for name in ("config.json", "preprocessor_config.json") if not (folder / name).is_file()]
    if not any(p.suffix in (".safetensors", ".bin") for p in folder.iterdir()):
        missing.append("weights (*.safetensors)")
    if missing:
        raise MissingFileError(f"{who} is incomplete: missing {', '.join(missing)}", _hint(folder))
    try:
        config = json.loads((folder / "config.json").read_text())
    except ValueError as exc:
        raise MissingFileError(f"{who}: config.json does not parse ({exc})", _hint(folder)) from None
    if config.get("model_type") != "depth_anything":
        raise MissingFileError(
            f"{who} holds a {config.get('model_type')!r} model, not depth_anything", "point model_path at a Depth Anything (V1 or V2) folder"
        )
    return config


class DepthAnythingEstimator:
    """Depth Anything on every frame of a video; the model is loaded once, at build."""

    def __init__(self, config: DepthAnythingConfig) -> None:
        require_modules(NAME, ("torch", "transformers", "huggingface_hub"), INSTALL)
        self.config = config
        self.folder = self._folder(config)
        model_config = check_model_folder(self.folder)

        from transformers import AutoImageProcessor, AutoModelForDepthEstimation
        from transformers.utils import logging

        self.device = resolve_device(NAME, config.device)
        self.dtype = resolve_dtype(config.dtype, self.device)
        self.kind = model_config.get("depth_estimation_type", "relative")
        self.depth_kind = "metric" if self.kind == "metric" else "relative"  # how the runner stores it
        logging.disable_progress_bar()
        self.processor = AutoImageProcessor.from_pretrained(self.folder, local_files_only=True)
        self.model = AutoModelForDepthEstimation.from_pretrained(self.folder, local_files_only=True, dtype=self.dtype)
        self.model.to(self.device).eval()

    @staticmethod
    def _folder(config: DepthAnythingConfig) -> Path:
        if config.model_path is not None:
            return Path(config.model_path).expanduser()
        from huggingface_hub import snapshot_download

        try:
            return Path(snapshot_download(config.hub_id, local_files_only=not config.allow_download))
        except Exception as exc:  # noqa: BLE001 - offline, unknown id: all end here
            raise MissingFileError(
                f"{NAME}: model {config.hub_id} is not in the local Hugging Face cache ({type(exc).__name__})",
                "set model_path to a local model folder, or allow_download: true where the hub is reachable",
            ) from None

    def estimate(self, video: Video) -> NDArray[np.float32]:
        import torch

        frames = np.asarray(video.frames)
        height, width = frames.shape[1:3]
        size = None if self.config.input_size is None else {"height": self.config.input_size, "width": self.config.input_size}
        predictions = []
        with torch.inference_mode():
            for start in range(0, len(frames), self.config.batch_size):
                batch = list(frames[start:start + self.config.batch_size])
                inputs = self.processor(images=batch, return_tensors="pt", **({"size": size} if size else {}))
                pixels = inputs["pixel_values"].to(self.device, self.dtype)
                predicted = self.model(pixel_values=pixels).predicted_depth
                resized = torch.nn.functional.interpolate(predicted[:, None].float(), size=(height, width), mode="bilinear", align_corners=False)
                predictions.append(resized[:, 0].cpu().numpy())
        raw = np.concatenate(predictions, axis=0)
        if self.kind == "metric":
            return np.clip(np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0), 0.0, None).astype(np.float32)
        return disparity_to_relative_depth(raw, self.config.min_disparity_ratio)
