"""What a real RGB-D camera does to a clean rendered picture, for measuring perception under it.

:func:`degrade` adds depth noise that grows with distance, holes (blobs of missing depth and
missing depth along depth edges, as stereo and time-of-flight cameras leave them) and pixel
noise on the colour image. It is an evaluation tool: nothing in a pipeline calls it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from caster_core.pointclouds import depth_jumps
from caster_core.types import Observation

__all__ = ["SensorNoise", "degrade"]


@dataclass(frozen=True)
class SensorNoise:
    """The error model, defaults roughly an active-stereo camera at 0.5-1.5 m.

    ``depth_sigma_m_at_1m``: depth noise std (m) at 1 m, growing with the square of the depth;
    ``hole_fraction``: share of pixels lost in blobs of about ``hole_size_px`` across;
    ``edge_jump_m``: depth jumps between neighbours above this lose both pixels (0 = off);
    ``rgb_sigma``: colour noise std (0-255 scale)."""

    depth_sigma_m_at_1m: float = 0.002
    hole_fraction: float = 0.03
    hole_size_px: int = 7
    edge_jump_m: float = 0.03
    rgb_sigma: float = 4.0

    def __post_init__(self) -> None:
        if min(self.depth_sigma_m_at_1m, self.hole_fraction, self.edge_jump_m, self.rgb_sigma) < 0 or self.hole_size_px < 1:
            raise ValueError("sensor noise settings must be non-negative (hole_size_px at least 1)")


def degrade(observation: Observation, noise: SensorNoise, seed: int) -> Observation:
    """The observation as the noisy camera would see it (same intrinsics, pose, segmentation).
    Same observation, noise and seed -> the same picture."""
    rng = np.random.default_rng(seed)
    depth = observation.depth.astype(np.float64).copy()
    valid = depth > 0
    depth[valid] += rng.normal(0.0, 1.0, int(valid.sum())) * noise.depth_sigma_m_at_1m * depth[valid] ** 2
    H, W = depth.shape
    lost = np.zeros((H, W), bool)
    if noise.hole_fraction > 0:
        size = noise.hole_size_px
        centres = rng.random((H, W)) < noise.hole_fraction / (size * size)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        lost |= cv2.dilate(centres.astype(np.uint8), kernel) > 0
    if noise.edge_jump_m > 0:
        lost |= depth_jumps(observation.depth, noise.edge_jump_m)
    depth[lost] = 0.0
    rgb = observation.rgb.astype(np.float64) + rng.normal(0.0, noise.rgb_sigma, observation.rgb.shape)
    return Observation(
        rgb=np.clip(np.rint(rgb), 0, 255).astype(np.uint8), depth=np.maximum(depth, 0.0).astype(np.float32),
        intrinsics=observation.intrinsics, X_WC=observation.X_WC, segmentation=observation.segmentation,
        labels=observation.labels,
    )
