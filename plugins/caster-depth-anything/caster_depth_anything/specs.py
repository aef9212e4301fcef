"""Config and spec of the ``depth_anything`` DepthEstimator. Light: imports neither torch nor
transformers, so listing, schemas and ``caster pipeline validate`` work without the extra.

Pipeline stage block::

    depth_estimator: {plugin: depth_anything, model_path: /models/Depth-Anything-V2-Small-hf}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator

from caster_core.model_runtime import check_device_name
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["DepthAnythingConfig", "DEPTH_ANYTHING", "INSTALL", "DEFAULT_HUB_ID"]

INSTALL = "pip install -e 'plugins/caster-depth-anything[models]'"
DEFAULT_HUB_ID = "depth-anything/Depth-Anything-V2-Small-hf"


class DepthAnythingConfig(PluginConfig):
    """Where the model is and how it runs."""

    model_path: Path | None = Field(
        default=None,
        description=(
            "Local folder of a transformers Depth Anything model (config.json, weights, preprocessor_config.json), "
            "relative to the pipeline spec's folder. null = hub_id from the local Hugging Face cache."
        ),
    )
    hub_id: str = Field(default=DEFAULT_HUB_ID, description="Hugging Face hub id used when model_path is null (read from the local cache).")
    allow_download: bool = Field(default=False, description="Let hub_id download when it is not cached (only where the hub is reachable).")
    device: str = Field(default="auto", description="Torch device: auto (cuda when available, else cpu), cpu, cuda or cuda:N.")
    dtype: Literal["auto", "float16", "bfloat16", "float32"] = Field(
        default="auto", description="Compute dtype: auto = float16 on CUDA, float32 on CPU."
    )
    batch_size: int = Field(default=8, ge=1, description="Frames per forward pass.")
    input_size: int | None = Field(
        default=None, ge=14,
        description="Shorter side (px) the frames are resized to for the model (kept aspect, multiple of 14); null = the processor's (518).",
    )
    min_disparity_ratio: float = Field(
        default=0.01, gt=0, lt=1,
        description="Relative models: pixels whose disparity is below this fraction of the clip's median are unknown (0): too far to invert.",
    )

    @field_validator("device")
    @classmethod
    def _device_known(cls, value: str) -> str:
        return check_device_name(value)


def check_config(folder: Path) -> dict[str, Any]:
    """Contract-check config: a tiny random Depth Anything model saved into ``folder``."""
    from caster_depth_anything.tiny import save_tiny_model

    return {"model_path": str(save_tiny_model(folder / "depth_anything")), "device": "cpu", "batch_size": 4}


DEPTH_ANYTHING = PluginSpec(
    kind=Kind.DEPTH_ESTIMATOR,
    name="depth_anything",
    factory="caster_depth_anything.estimator:DepthAnythingEstimator",
    config=DepthAnythingConfig,
    summary="Monocular depth per frame from a Depth Anything model (relative: 1/disparity normalised per clip; metric: metres).",
    install_hint=INSTALL,
    check_config=check_config,
)
"""The ``depth_anything`` depth estimator."""
