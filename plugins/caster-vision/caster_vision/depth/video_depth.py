"""The ``video_depth`` DepthEstimator: the depth the video already carries.

A real monocular model plugin implements the same :class:`caster_core.protocols.DepthEstimator`
interface: ``estimate(video) -> float32 (T, H, W)``, finite, >= 0, 0 where unknown. Its
output may be *relative* (correct up to an unknown affine map ``a * d + b``, the same for the
whole clip); the tracker (``rigid_flow``) fits ``a`` and ``b`` against the observation's
metric depth over the static background, so the model never needs the camera's scale.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.types import Video
from caster_vision.specs import VideoDepthConfig

__all__ = ["VideoDepthEstimator"]


class VideoDepthEstimator:
    """Returns ``video.depth`` as ``float32 (T, H, W)`` (non-finite and negative values -> 0); a
    video without depth raises BadInputError, or gives all zeros with ``on_missing: zeros``."""

    def __init__(self, config: VideoDepthConfig | None = None) -> None:
        self.config = config or VideoDepthConfig()

    def estimate(self, video: Video) -> NDArray[np.float32]:
        if video.depth is None:
            if self.config.on_missing == "zeros":
                return np.zeros(video.frames.shape[:3], np.float32)
            raise BadInputError(
                "video_depth: the video carries no depth",
                "generate videos with depth (e.g. scripted with depth: metric or monocular) or use a monocular depth model plugin",
            )
        depth = np.asarray(video.depth, dtype=np.float32)
        return np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0.0)).astype(np.float32)
