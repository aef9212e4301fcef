"""Checks for DepthEstimators, on a synthetic video made in code."""

from __future__ import annotations

import numpy as np

from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.synthetic import square_scene
from caster_core.types import Video


def _videos() -> tuple[tuple[str, Video], ...]:
    video = square_scene(seed=2, num_frames=8).video
    return (("video with depth", video), ("video without depth", Video(frames=video.frames, fps=video.fps)))


@contract(Kind.DEPTH_ESTIMATOR)
def returns_float32_depth(ctx: CheckContext) -> None:
    """estimate returns float32 (T, H, W) depth, finite and >= 0 (0 = unknown)."""
    estimator = ctx.build()
    for what, video in _videos():
        depth = estimator.estimate(video)
        require(isinstance(depth, np.ndarray), f"{what}: estimate returned a {type(depth).__name__}, not an array")
        require(depth.dtype == np.float32, f"{what}: depth is {depth.dtype}, expected float32")
        require(depth.shape == video.frames.shape[:3], f"{what}: depth is {depth.shape}, expected {video.frames.shape[:3]}")
        require(bool(np.all(np.isfinite(depth))), f"{what}: depth has non-finite values (use 0 for unknown)")
        require(bool(np.all(depth >= 0)), f"{what}: depth has negative values (min {float(depth.min())})")


@contract(Kind.DEPTH_ESTIMATOR)
def deterministic(ctx: CheckContext) -> None:
    """The same video gives the same depth twice, and from a fresh instance."""
    first, second = ctx.build(), ctx.build()
    for what, video in _videos():
        a = np.asarray(first.estimate(video))
        require(np.array_equal(a, np.asarray(first.estimate(video)), equal_nan=True), f"{what}: two calls differ")
        require(np.array_equal(a, np.asarray(second.estimate(video)), equal_nan=True), f"{what}: a fresh instance differs")
