"""Config and spec of the ``owlv2_sam2`` Segmenter. Light: imports neither torch nor
transformers, so listing, schemas and ``caster pipeline validate`` work without the extra.

Pipeline stage block::

    segmenter:
      plugin: owlv2_sam2
      owlv2_path: /models/owlv2-base-patch16-ensemble
      sam2_path: /models/sam2.1-hiera-tiny
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator

from caster_core.model_runtime import check_device_name
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["Owlv2Sam2Config", "OWLV2_SAM2", "INSTALL", "OWLV2_HUB_ID", "SAM2_HUB_ID"]

INSTALL = "pip install -e 'plugins/caster-owlv2-sam2[models]'"
OWLV2_HUB_ID = "google/owlv2-base-patch16-ensemble"
SAM2_HUB_ID = "facebook/sam2.1-hiera-tiny"


class Owlv2Sam2Config(PluginConfig):
    """Where the two models are and how they run."""

    owlv2_path: Path = Field(
        description=(
            f"Local folder of a transformers OWLv2 detector (config.json, weights, tokenizer; e.g. {OWLV2_HUB_ID}), "
            "relative to the pipeline spec's folder. Loaded with local_files_only: nothing downloads."
        ),
    )
    sam2_path: Path = Field(
        description=(
            f"Local folder of a transformers SAM 2 model (config.json, weights; e.g. {SAM2_HUB_ID}), "
            "relative to the pipeline spec's folder. Loaded with local_files_only: nothing downloads."
        ),
    )
    box_threshold: float = Field(
        default=0.1, ge=0, le=1,
        description="Least OWLv2 score (sigmoid of the box-query logit) for a box to count; an object without a box above it gets an all-false mask.",
    )
    device: str = Field(default="cpu", description="Torch device: cpu, cuda or cuda:N.")
    dtype: Literal["auto", "float16", "bfloat16", "float32"] = Field(
        default="auto", description="Compute dtype of both models: auto = float16 on CUDA, float32 on CPU."
    )

    @field_validator("device")
    @classmethod
    def _device_known(cls, value: str) -> str:
        return check_device_name(value, allow_auto=False)


def check_config(folder: Path) -> dict[str, Any]:
    """Contract-check config: tiny random OWLv2 and SAM 2 models saved into ``folder``."""
    from caster_owlv2_sam2.tiny import save_tiny_owlv2, save_tiny_sam2

    return {
        "owlv2_path": str(save_tiny_owlv2(folder / "owlv2")),
        "sam2_path": str(save_tiny_sam2(folder / "sam2")),
        "device": "cpu",
    }


OWLV2_SAM2 = PluginSpec(
    kind=Kind.SEGMENTER,
    name="owlv2_sam2",
    factory="caster_owlv2_sam2.segmenter:Owlv2Sam2Segmenter",
    config=Owlv2Sam2Config,
    summary="Open-vocabulary segmentation: one OWLv2 box per object description, its mask from SAM 2 (needs local weights).",
    install_hint=INSTALL,
    check_config=check_config,
)
