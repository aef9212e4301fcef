"""A tiny random-weight Depth Anything model (a 4-layer DINOv2 backbone of width 16), built in
code and saved with its image processor, for tests and contract checks. Its depth is noise."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

__all__ = ["save_tiny_model"]


def save_tiny_model(folder: Path, depth_estimation_type: Literal["relative", "metric"] = "relative") -> Path:
    """Save a tiny Depth Anything model and a DPT image processor (28 px input) into ``folder``."""
    import torch
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config, DPTImageProcessorPil
    from transformers.utils import logging

    logging.disable_progress_bar()
    torch.manual_seed(0)
    backbone = Dinov2Config(
        hidden_size=16, num_hidden_layers=4, num_attention_heads=2, intermediate_size=32, image_size=28, patch_size=14,
        out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False, initializer_range=0.2,
    )
    config = DepthAnythingConfig(
        backbone_config=backbone, reassemble_hidden_size=16, patch_size=14, neck_hidden_sizes=[8, 8, 8, 8],
        fusion_hidden_size=8, head_hidden_size=8, depth_estimation_type=depth_estimation_type,
        max_depth=1 if depth_estimation_type == "relative" else 20,
        initializer_range=0.2,  # wide enough that the random features reach the output (0.02 gives ~1e-8)
    )
    model = DepthAnythingForDepthEstimation(config).eval()
    folder = Path(folder)
    model.save_pretrained(folder)
    DPTImageProcessorPil(size={"height": 28, "width": 28}, keep_aspect_ratio=True, ensure_multiple_of=14).save_pretrained(folder)
    return folder
