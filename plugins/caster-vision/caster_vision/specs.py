"""Configs and specs of the ``rigid_flow`` Tracker and the ``video_depth`` DepthEstimator.
Light: imports neither OpenCV nor the implementations.

Pipeline stage blocks::

    tracker: {plugin: rigid_flow, max_points: 200}
    depth_estimator: {plugin: video_depth}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["RigidFlowConfig", "VideoDepthConfig", "RIGID_FLOW", "VIDEO_DEPTH"]


class RigidFlowConfig(PluginConfig):
    """Feature, optical-flow, depth-alignment, rigid-fit and smoothing settings of ``rigid_flow``."""

    objects: Literal["targets", "targets_and_context", "all"] = Field(
        default="targets", description="Which task objects to track: the targets, targets + context objects, or every scene object."
    )
    max_points: int = Field(default=200, ge=4, description="Most feature points per object (cv2.goodFeaturesToTrack maxCorners).")
    quality_level: float = Field(default=0.01, gt=0, lt=1, description="goodFeaturesToTrack qualityLevel (relative corner strength).")
    min_distance_px: float = Field(default=4.0, gt=0, description="Smallest distance (px) between feature points.")
    erode_px: int = Field(default=2, ge=0, description="Erode each first-frame mask by this many pixels before seeding (keeps points off the outline).")
    lk_window_px: int = Field(default=15, ge=3, description="Lucas-Kanade window side (px, odd recommended).")
    lk_levels: int = Field(default=3, ge=0, description="Lucas-Kanade pyramid levels above the full image.")
    lk_iterations: int = Field(default=20, ge=1, description="Lucas-Kanade iterations per level.")
    fb_threshold_px: float = Field(default=1.0, gt=0, description="Forward-backward check: a point whose back-tracked position misses by more (px) is dropped.")
    reseed_ratio: float = Field(
        default=0.6, ge=0, le=1,
        description="Re-seed points inside the propagated mask when fewer than this fraction of the first-frame count remain.",
    )
    reseed_depth_tolerance_m: float = Field(
        default=0.02, gt=0, description="A re-seeded point is kept only when its depth is within this (m) of the propagated object's depth (rejects occluders)."
    )
    min_inliers: int = Field(default=4, ge=3, description="Fewest rigid-fit inliers for a frame to count as tracked (visible).")
    min_rotation_points: int = Field(
        default=30, ge=3,
        description="With fewer rigid-fit inliers than this, only the translation is updated (rotation held): few points give a biased rotation.",
    )
    pixel_sigma_px: float = Field(
        default=0.5, gt=0, description="Std (px) of a tracked point's position in the joint pixel-and-depth refinement of each frame's fit.",
    )
    rotation_prior_rad: float = Field(
        default=0.02, gt=0, description="Std (rad per axis) of the frame-to-frame rotation prior of the refinement: few points turn the object less.",
    )
    reprojection_threshold_px: float = Field(
        default=3.0, gt=0, description="Largest reprojection error (px) of a rigid-fit inlier (with depth, besides the 3-D threshold).",
    )
    relocalize: bool = Field(
        default=True, description="Re-detect a lost object anywhere in the frame (ORB matches of its frame-0 keypoints + 3-D RANSAC), with video depth.",
    )
    relocalize_features: int = Field(default=300, ge=8, description="Most ORB keypoints on the object in frame 0 (4x this many per frame searched).")
    relocalize_min_inliers: int = Field(default=8, ge=4, description="Fewest 3-D RANSAC inliers of a re-detection.")
    colour_redetect: bool = Field(
        default=True,
        description="With video depth, find a lost object that re-detection by ORB misses by its frame-0 colour "
        "(the mask-sized window with the most object colour; rotation held).",
    )
    fill_gaps: bool = Field(
        default=True, description="Interpolate the pose over lost frames between two tracked frames (instead of holding it); still not visible.",
    )
    ransac_iterations: int = Field(default=64, ge=1, description="RANSAC hypotheses (3-point Kabsch) per frame.")
    depth_patch_px: int = Field(
        default=3, ge=0, description="A point's depth is the median of the known depths within this radius (px): suppresses per-pixel noise."
    )
    reference_depth_tolerance_m: float = Field(
        default=0.05, gt=0,
        description="Frame-0 reference points take the observation's metric depth where it agrees with the aligned video depth within this (m), else the video depth.",
    )
    inlier_threshold_m: float = Field(default=0.02, gt=0, description="3-D residual (m) under which a point is a rigid-fit inlier.")
    pnp_threshold_px: float = Field(default=3.0, gt=0, description="Reprojection error (px) of a PnP inlier, used when the video has no depth.")
    seed: int = Field(default=0, description="Seed of the RANSAC sampling (same seed + same video = same track).")
    require_depth: bool = Field(
        default=False, description="Raise when the video carries no depth; false = frame 0 from the observation depth, then PnP at lower confidence."
    )
    no_depth_confidence: float = Field(default=0.5, ge=0, le=1, description="Confidence factor of frames tracked by PnP (no video depth).")
    align_samples: int = Field(default=20000, ge=10, description="Background pixels sampled for the depth scale-and-shift fit.")
    align_iterations: int = Field(default=10, ge=1, description="Iteratively reweighted least-squares rounds (Huber weights) of the depth fit.")
    template_threshold: float = Field(
        default=0.25, gt=0, le=1,
        description="Fallback for featureless objects: largest normalised squared difference of a template match that counts as found.",
    )
    template_search_px: int = Field(
        default=24, ge=1, description="Fallback for featureless objects: search this many px around the last match (a tiny template matches clutter far away).",
    )
    model_search: Literal["hinged", "all", "off"] = Field(
        default="hinged",
        description="With video depth, check poses against the scene's geometry of the object (render-and-compare on depth and colour): "
        "hinged = hinged parts, every frame, over their one angle; all = also free objects where flow is weak or contradicted "
        "(experimental: ambiguous under heavy occlusion); off = flow alone.",
    )
    model_spacing_m: float = Field(default=0.006, gt=0, description="Spacing (m) of the surface samples of the render-and-compare search.")
    model_points: int = Field(default=1500, ge=50, description="Most surface samples per object in the render-and-compare search.")
    model_tolerance_m: float = Field(
        default=0.02, gt=0, description="Depth agreement (m) of a surface sample with the frame (at least 2.5x the measured depth noise).",
    )
    model_margin: float = Field(
        default=0.05, ge=0, description="A free object takes the searched pose only when it scores this much above the flow estimate (score in [-1, 1]).",
    )
    model_min_score: float = Field(default=0.3, ge=-1, le=1, description="Lowest render-and-compare score of a pose that counts as found.")
    smoothing: float = Field(
        default=0.8, gt=0, le=1,
        description="Forward-backward exponential smoothing factor on position; 1 = off, smaller = smoother.",
    )
    rotation_smoothing: float = Field(
        default=0.3, gt=0, le=1,
        description="The same factor on rotation (SLERP toward each frame's estimate); 1 = off. Rotation is the noisier estimate.",
    )


class VideoDepthConfig(PluginConfig):
    """What ``video_depth`` does with a video that carries no depth."""

    on_missing: Literal["error", "zeros"] = Field(
        default="error",
        description="A video without depth: error (BadInputError with a hint), or zeros (all pixels unknown, as the protocol allows).",
    )


def video_depth_check_config(folder: Path) -> dict[str, Any]:
    """Contract-check config: the checks also feed a video without depth and expect an array."""
    return {"on_missing": "zeros"}


RIGID_FLOW = PluginSpec(
    kind=Kind.TRACKER,
    name="rigid_flow",
    factory="caster_vision.tracking.rigid_flow:RigidFlowTracker",
    config=RigidFlowConfig,
    summary="RGB-D rigid tracker: LK feature flow with forward-backward check, depth aligned to the observation, RANSAC Kabsch.",
    capabilities=frozenset({"rgbd_tracking"}),
    install_hint="pip install -e plugins/caster-vision",
)
"""The ``rigid_flow`` tracker."""

VIDEO_DEPTH = PluginSpec(
    kind=Kind.DEPTH_ESTIMATOR,
    name="video_depth",
    factory="caster_vision.depth.video_depth:VideoDepthEstimator",
    config=VideoDepthConfig,
    summary="Returns the depth attached to the video (metric or relative); errors when there is none.",
    install_hint="pip install -e plugins/caster-vision",
    check_config="caster_vision.specs:video_depth_check_config",
)
"""The ``video_depth`` depth estimator."""
