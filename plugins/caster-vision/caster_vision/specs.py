"""Configs and specs of the ``rigid_flow`` Tracker, the ``video_depth`` DepthEstimator, the
``colour_depth`` Segmenter and the ``primitives`` TwinBuilder.
Light: imports neither OpenCV nor the implementations.

Pipeline stage blocks::

    tracker: {plugin: rigid_flow, max_points: 200}
    depth_estimator: {plugin: video_depth}
    segmenter: {plugin: colour_depth}
    twin_builder: {plugin: primitives}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = [
    "COLOUR_DEPTH", "PRIMITIVES", "RIGID_FLOW", "VIDEO_DEPTH",
    "ColourDepthConfig", "PrimitivesConfig", "RigidFlowConfig", "VideoDepthConfig",
]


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
    appearance_check: bool = Field(
        default=True,
        description="Check every tracked frame against the frame (depth and frame-0 colour where the track puts the object): "
        "frames where the object is not there, or no longer looks like itself, are lost; confidence falls with the match.",
    )
    appearance_points: int = Field(default=400, ge=10, description="Frame-0 object points the appearance check projects per frame.")
    appearance_min_points: int = Field(default=15, ge=1, description="Fewest judged (in view, not hidden) points for the check to decide a frame.")
    appearance_tolerance_m: float = Field(
        default=0.03, gt=0, description="Depth (m) by which the frame may differ from a point's: nearer = hidden, farther = the object is not there.",
    )
    lost_appearance: float = Field(
        default=0.1, ge=0, le=1, description="A frame whose share of matching points is under this fraction of frame 0's is lost.",
    )
    below_table_scale_m: float = Field(
        default=0.05, gt=0, description="A pose this far (m) below the table (its lowest point) has confidence 0; linear above.",
    )
    smoothing: float = Field(
        default=0.8, gt=0, le=1,
        description="Forward-backward exponential smoothing factor on position; 1 = off, smaller = smoother.",
    )
    rotation_smoothing: float = Field(
        default=0.3, gt=0, le=1,
        description="The same factor on rotation (SLERP toward each frame's estimate); 1 = off. Rotation is the noisier estimate.",
    )


class ColourDepthConfig(PluginConfig):
    """How ``colour_depth`` finds the table, cuts regions and matches them to descriptions."""

    fill_holes_px: int = Field(default=200, ge=0, description="Depth holes of at most this many pixels are filled from their surroundings first (0 = off).")
    plane_threshold_m: float = Field(default=0.004, gt=0, description="RANSAC inlier distance (m) of the table plane.")
    plane_iterations: int = Field(default=300, ge=10, description="RANSAC hypotheses of the table plane.")
    min_height_m: float = Field(default=0.006, ge=0, description="Pixels higher than this (m) above the table plane are foreground.")
    max_height_m: float = Field(default=0.6, gt=0, description="Pixels higher than this (m) above the table are ignored (the arm, people).")
    robot_base_radius_m: float = Field(
        default=0.2, ge=0, description="Pixels within this distance (m) of the robot base's vertical axis (W's z axis) are ignored.",
    )
    depth_jump_m: float = Field(default=0.015, gt=0, description="Neighbouring pixels whose depths differ by more (m) belong to different regions.")
    lightness_weight: float = Field(default=0.35, ge=0, description="Weight of lightness against hue in colour distances (shading changes lightness).")
    darkest_shading: float = Field(default=0.12, gt=0, description="Darkest shadow: a colour word matches its colour scaled (linear RGB) down to this factor.")
    brightest_shading: float = Field(default=1.25, gt=0, description="Brightest highlight: ... and up to this factor.")
    max_colour_distance: float = Field(
        default=45.0, gt=0, description="A region farther than this (Lab, 8-bit scale) from every colour of a description never matches it.",
    )
    region_darkest_shading: float = Field(
        default=0.2, gt=0, description="Naming a region: its mean colour matches a colour word scaled down to this factor at darkest.",
    )
    max_region_distance: float = Field(
        default=35.0, gt=0, description="A region whose mean colour is farther than this (Lab) from every colour of a description is not that object.",
    )
    size_weight: float = Field(
        default=15.0, ge=0, description="Largest penalty (Lab units) for a small region against the picture's largest: specks lose to whole objects.",
    )
    place_weight: float = Field(default=20.0, ge=0, description="Largest penalty (Lab units) a place word ('left', 'far') puts on a region.")
    min_region_px: int = Field(default=30, ge=1, description="Regions smaller than this (px) are dropped.")
    join_px: int = Field(
        default=1, ge=1, description="Regions of an object's colours this close (px) to it, at the same depth (within depth_jump_m), join it.",
    )
    outline_close_px: int = Field(
        default=11, ge=1, description="Before filling the holes inside an object's outline, gaps up to this size (px) in it are closed (depth holes).",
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

COLOUR_DEPTH = PluginSpec(
    kind=Kind.SEGMENTER,
    name="colour_depth",
    factory="caster_vision.segmentation.colour_depth:ColourDepthSegmenter",
    config=ColourDepthConfig,
    summary="Objects standing on the table (RANSAC plane from depth), cut at depth edges and named by the colour words of their descriptions; no weights.",
    install_hint="pip install -e plugins/caster-vision",
)
"""The ``colour_depth`` segmenter."""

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


# --- the ``primitives`` TwinBuilder -------------------------------------------------------------

PrimitiveKind = Literal["box", "cylinder", "sphere", "capsule", "ellipsoid", "bucket", "bowl", "pan", "basket", "tray"]


class PrimitivesConfig(PluginConfig):
    """Table, fitting, container, completion and physics settings of the ``primitives`` twin
    builder. Lengths in metres, in the table frame (z = height above the fitted table plane)."""

    seed: int = Field(default=0, ge=0, description="Seed of the RANSAC fits (table plane, circles): same picture + same seed = same scene.")
    plane_threshold_m: float = Field(default=0.004, gt=0, description="Table RANSAC: largest distance (m) of an inlier from the plane.")
    plane_iterations: int = Field(default=300, ge=1, description="Table RANSAC: 3-point hypotheses.")
    plane_max_tilt_deg: float = Field(default=20.0, gt=0, le=90, description="Table RANSAC: largest tilt (deg) of the table's normal from W's z axis.")
    table_min_size_m: tuple[float, float] = Field(
        default=(0.6, 0.6), description="Smallest table top (x, y, m): the seen part of the table grows about its centre to this."
    )
    table_max_size_m: tuple[float, float] = Field(default=(2.0, 2.0), description="Largest table top (x, y, m).")
    table_margin_m: float = Field(default=0.03, ge=0, description="The table top holds every built object's footprint with this margin (m).")
    table_friction: float = Field(default=1.0, ge=0, description="Sliding friction of the built table top.")
    erode_px: int = Field(default=1, ge=0, description="Erode each mask by this many pixels (drops pixels mixing object and background).")
    min_points: int = Field(
        default=20, ge=3, description="Fewest points with depth an eroded mask must keep; below it the mask is used uneroded."
    )
    min_fit_points: int = Field(
        default=50, ge=3, description="An object with fewer points is a box on their footprint (too few to tell shapes apart).",
    )
    fit_points: int = Field(default=1500, ge=50, description="Most points per object the shape fits use (an even subsample).")
    outlier_margin: float = Field(
        default=0.25, ge=0,
        description="Drop an object's points beyond its 2nd-98th percentile range in x, y or height by more than this fraction of the range plus 1 cm.",
    )
    top_percentile: float = Field(default=99.0, gt=50, le=100, description="An object's top is this percentile of its points' heights (m).")
    stacking: bool = Field(
        default=True,
        description="Rest an object on the surface the camera sees right below its lowest visible points when that is above the table "
        "(a block on a board; a box overhanging the board's edge keeps its lowest visible height); false = everything on the table.",
    )
    support_min_m: float = Field(default=0.006, ge=0, description="Stacking: a support lower than this (m) above the table is the table.")
    cavity_min_depth_m: float = Field(default=0.008, gt=0, description="Containers: a cavity point lies at least this much (m) below the rim...")
    cavity_depth_fraction: float = Field(
        default=0.5, gt=0, lt=1,
        description="...and at least this fraction of the object's height or footprint half-width, whichever is less, below it "
        "(a sphere's or lying capsule's visible back drops about a quarter of its radius).",
    )
    cavity_min_share: float = Field(
        default=0.4, gt=0, le=1,
        description="Containers: try container shapes when at least this share of the points over the back and the middle of the footprint are cavity points.",
    )
    wall_thickness_m: float = Field(
        default=0.004, gt=0,
        description="Containers: wall thickness (m) the fits start from; buckets and bowls then fit it (the curvature of the outer front wall "
        "and of the inner back wall place both) within half to 4x this (at least 2 cm); pans, baskets and trays keep it.",
    )
    tray_max_height_m: float = Field(default=0.035, gt=0, description="An open box at most this tall (m) is a tray, a taller one a basket.")
    candidates: tuple[PrimitiveKind, ...] = Field(
        default=("box", "cylinder", "sphere", "capsule", "ellipsoid", "bucket", "bowl", "pan", "basket", "tray"),
        min_length=1,
        description="Shapes tried, in order of preference (simplest first); containers only where the points show a cavity.",
    )
    preference_step: float = Field(
        default=0.15, ge=0,
        description="A shape's misfit is multiplied by 1 + this x its rank (its place among the listed solids, box first; 1 for every "
        "container): a later shape must explain the points that much better.",
    )
    residual_floor_m: float = Field(
        default=0.0002, ge=0, description="Added to every residual (m) before the preference: residuals at the noise floor are a tie.",
    )
    residual_cap_m: float = Field(default=0.01, gt=0, description="A point's distance to a fitted surface counts at most this much (m) in the residual (robust mean).")
    mesh_residual_m: float = Field(
        default=0.006, gt=0,
        description="When the chosen shape's residual (m) is above this, build a mesh instead (only with mesh_dir; with 2 mm depth noise "
        "at 1 m a right shape's residual is about 1 mm).",
    )
    mesh_dir: Path | None = Field(
        default=None,
        description="Folder the mesh fallback writes <object>.stl to (absolute paths in the scene); null = no mesh fallback: the best shape is kept.",
    )
    free_space_weight_m: float = Field(
        default=0.005, ge=0,
        description="Added to a shape's residual (m) per unit share of its volume where the camera sees past it (a box's corners round a "
        "disc stick out over the table); 0 = off.",
    )
    free_space_tolerance_m: float = Field(
        default=0.006, gt=0,
        description="The camera sees past a point of a shape where its depth there is more than this (m) beyond the point; "
        "also how hidden box sides grow (while nothing is seen past the grown part).",
    )
    max_hidden_extension_m: float = Field(
        default=0.15, ge=0,
        description="Box completion: how far (m) a box side hidden behind something nearer may grow (and at most to the box's other "
        "horizontal extent); 0 = off.",
    )
    density_kg_m3: float = Field(
        default=500.0, gt=0, description="Density prior (kg/m^3): of the filled volume for solids, of the walls for containers."
    )
    mass_range_kg: tuple[float, float] = Field(default=(0.02, 2.0), description="Masses are clipped to this range (kg).")
    friction: float = Field(default=1.0, ge=0, description="Sliding friction given to every built object.")

    @model_validator(mode="after")
    def _ranges(self) -> PrimitivesConfig:
        if not 0 < self.mass_range_kg[0] <= self.mass_range_kg[1]:
            raise ValueError(f"mass_range_kg must be 0 < low <= high, got {list(self.mass_range_kg)}")
        if min(self.table_min_size_m) <= 0 or any(a > b for a, b in zip(self.table_min_size_m, self.table_max_size_m)):
            raise ValueError("table_min_size_m must be positive and at most table_max_size_m")
        return self


PRIMITIVES = PluginSpec(
    kind=Kind.TWIN_BUILDER,
    name="primitives",
    factory="caster_vision.twin.primitives:PrimitivesTwinBuilder",
    config=PrimitivesConfig,
    summary="Twin from one RGB-D picture: RANSAC table plane, then per mask the primitive or container whose surface explains the points best.",
    install_hint="pip install -e plugins/caster-vision",
)
"""The ``primitives`` twin builder."""
