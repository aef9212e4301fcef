"""Fake perception: a depth estimator, a segmenter and a colour-threshold tracker."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.camera import back_project
from caster_core.errors import BadInputError
from caster_core.geometry import normalize_quat
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig, TaskSpec
from caster_core.testing.synthetic import SQUARE_RGB, square_masks
from caster_core.types import ObjectTrack, Observation, Video

Channel = Annotated[int, Field(ge=0, le=255)]


# --- depth ------------------------------------------------------------------------------------


class FakeDepthEstimatorConfig(PluginConfig):
    constant_depth_m: float = Field(default=1.0, gt=0, description="Depth reported for a video without depth (m).")


class FakeDepthEstimator:
    """The video's own depth when it has one, else a constant; ``float32 (T, H, W)`` metres."""

    def __init__(self, config: FakeDepthEstimatorConfig) -> None:
        self.config = config

    def estimate(self, video: Video) -> NDArray[np.float32]:
        if video.depth is not None:
            return np.array(video.depth, dtype=np.float32)
        T, H, W = video.frames.shape[:3]
        return np.full((T, H, W), self.config.constant_depth_m, dtype=np.float32)


FAKE_DEPTH_ESTIMATOR = PluginSpec(
    kind=Kind.DEPTH_ESTIMATOR,
    name="fake_depth",
    factory=FakeDepthEstimator,
    config=FakeDepthEstimatorConfig,
    summary="Test fake: passes a video's own depth through, or a constant.",
)


# --- segmentation -----------------------------------------------------------------------------


class FakeSegmenterConfig(PluginConfig):
    min_pixels: int = Field(default=1, ge=1, description="Smaller masks are reported as all-false (object not found).")


class FakeSegmenter:
    """Masks ``bool (H, W)`` read off ``observation.segmentation`` and ``labels``; an object
    that is not labelled, or an observation without segmentation, gives an all-false mask."""

    def __init__(self, config: FakeSegmenterConfig) -> None:
        self.config = config

    def segment(self, observation: Observation, objects: Mapping[str, str]) -> Mapping[str, NDArray[np.bool_]]:
        H, W = observation.rgb.shape[:2]
        ids = {name: index for index, name in observation.labels.items()}
        masks: dict[str, NDArray[np.bool_]] = {}
        for name in objects:
            mask = np.zeros((H, W), bool)
            if observation.segmentation is not None and name in ids:
                mask = observation.segmentation == ids[name]
            masks[name] = mask if mask.sum() >= self.config.min_pixels else np.zeros((H, W), bool)
        return masks


FAKE_SEGMENTER = PluginSpec(
    kind=Kind.SEGMENTER,
    name="fake_segmenter",
    factory=FakeSegmenter,
    config=FakeSegmenterConfig,
    summary="Test fake: masks from the observation's segmentation image.",
)


# --- tracking ---------------------------------------------------------------------------------


class FakeTrackerConfig(PluginConfig):
    square_rgb: tuple[Channel, Channel, Channel] = Field(
        default=SQUARE_RGB, description="Colour of the target's square, RGB 0-255."
    )
    tolerance: int = Field(default=30, ge=0, le=255, description="Largest per-channel difference still counted as the square's colour.")
    min_pixels: int = Field(default=2, ge=1, description="Pixels of the colour a frame needs for the square to count as seen.")
    lost_confidence: float = Field(
        default=0.1, ge=0, lt=1, description="Confidence while holding the last pose of a lost square (below 1, that of a seen one)."
    )


class FakeTracker:
    """Tracks the task's first target as the square of colour ``square_rgb``.

    Per frame: the pixels of that colour; their centroid ``(u, v)`` and median depth (the
    video's depth, else the observation's) are back-projected through
    ``observation.intrinsics`` and ``X_WC`` into ``W``. Orientation is held at the target's
    scene orientation. Confidence is 1 for a square clear of the image border, 0.5 for one
    touching it (it may be cut off), ``lost_confidence`` while the last pose is held for a
    lost square, 0 before it is first seen (the scene pose is held). Tolerance at 64x48 px:
    half a pixel of centroid, about 1 cm at 1 m.
    """

    def __init__(self, config: FakeTrackerConfig) -> None:
        self.config = config

    def track(self, video: Video, observation: Observation, task: TaskSpec) -> Mapping[str, ObjectTrack]:
        W, H = video.size
        if (W, H) != (observation.intrinsics.width, observation.intrinsics.height):
            raise BadInputError(
                f"the video is {W}x{H} but the observation is {observation.intrinsics.width}x{observation.intrinsics.height}"
            )
        target = task.targets[0]
        scene_pose = np.asarray(next(o.pose for o in task.scene.objects if o.name == target), float)
        scene_pose[3:] = normalize_quat(scene_pose[3:])
        depth = video.depth if video.depth is not None else np.broadcast_to(observation.depth, video.frames.shape[:3])
        masks = square_masks(video.frames, self.config.square_rgb, self.config.tolerance)
        T = video.num_frames
        poses = np.repeat(scene_pose[None], T, axis=0)
        visible = np.zeros(T, bool)
        confidence = np.zeros(T)
        last = scene_pose[:3]
        lost_confidence = 0.0
        for t in range(T):
            rows, cols = np.nonzero(masks[t])
            z = depth[t][rows, cols]
            z = z[z > 0]
            if rows.size >= self.config.min_pixels and z.size:
                uv = np.array([[cols.mean(), rows.mean()]])
                last = back_project(uv, np.array([np.median(z)]), observation.intrinsics, observation.X_WC)[0]
                on_border = rows.min() == 0 or cols.min() == 0 or rows.max() == H - 1 or cols.max() == W - 1
                visible[t] = True
                confidence[t] = 0.5 if on_border else 1.0
                lost_confidence = self.config.lost_confidence
            else:
                confidence[t] = lost_confidence
            poses[t, :3] = last
        return {target: ObjectTrack(poses_W=poses, visibility=visible, confidence=confidence)}


FAKE_TRACKER = PluginSpec(
    kind=Kind.TRACKER,
    name="fake_tracker",
    factory=FakeTracker,
    config=FakeTrackerConfig,
    capabilities=frozenset({"rgbd_tracking"}),
    summary="Test fake: finds the first target's coloured square and back-projects it with depth.",
)
