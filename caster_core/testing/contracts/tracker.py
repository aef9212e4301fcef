"""Checks for Trackers, on a synthetic video of a square following a known world path.

The case (:func:`caster_core.testing.synthetic.square_scene`) is the tiny task seen by its
64x48 ``front`` camera; the block's square (magenta, 6 px) moves from the block to the bowl,
lifted in the middle, and the video carries exact per-frame depth.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.synthetic import SquareScene, square_scene
from caster_core.types import ObjectTrack, Video

RECOVERY_TOLERANCE_M = 0.02
"""Largest position error (m) allowed on any frame by :func:`recovers_synthetic_motion`."""

CASE_SEED = 7


def _case() -> SquareScene:
    return square_scene(seed=CASE_SEED, num_frames=24, fps=24.0)


def _target_track(tracks: Any, case: SquareScene, what: str) -> ObjectTrack:
    require(isinstance(tracks, Mapping), f"{what}: track returned a {type(tracks).__name__}, not a mapping")
    target = case.task.targets[0]
    require(target in tracks, f"{what}: no track for the target '{target}' (got {sorted(tracks)})")
    track = tracks[target]
    require(isinstance(track, ObjectTrack), f"{what}: the track is a {type(track).__name__}, not an ObjectTrack")
    return track


@contract(Kind.TRACKER)
def tracks_task_objects(ctx: CheckContext) -> None:
    """track returns an ObjectTrack of video length for every target, keyed by scene names."""
    case = _case()
    tracks = ctx.build().track(case.video, case.observation, case.task)
    _target_track(tracks, case, "square video")
    scene_names = set(case.task.scene.object_names())
    unknown = sorted(set(tracks) - scene_names)
    require(not unknown, f"tracks for names that are not scene objects: {unknown}")
    missing = sorted(set(case.task.targets) - set(tracks))
    require(not missing, f"no track for the targets {missing}")
    for name, track in tracks.items():
        require(isinstance(track, ObjectTrack), f"'{name}': a {type(track).__name__}, not an ObjectTrack")
        require(track.num_frames == case.video.num_frames, f"'{name}': {track.num_frames} poses for {case.video.num_frames} frames")


@contract(Kind.TRACKER)
def deterministic(ctx: CheckContext) -> None:
    """The same video gives the same tracks twice, and from a fresh instance."""
    case = _case()
    first, second = ctx.build(), ctx.build()
    a = first.track(case.video, case.observation, case.task)
    for other, label in ((first.track(case.video, case.observation, case.task), "two calls"),
                         (second.track(case.video, case.observation, case.task), "a fresh instance")):
        require(sorted(a) == sorted(other), f"{label} gave tracks for {sorted(other)}, then {sorted(a)}")
        for name in a:
            same = all(np.array_equal(getattr(a[name], f), getattr(other[name], f)) for f in ("poses_W", "visibility", "confidence"))
            require(same, f"{label} gave a different track for '{name}'")


@contract(Kind.TRACKER)
def lost_target_lowers_confidence(ctx: CheckContext) -> None:
    """When the target vanishes for the last third, track still returns a full-length track
    (no exception) whose mean confidence there is below that of the frames it was seen."""
    case = _case()
    T = case.video.num_frames
    cut = 2 * T // 3
    frames = np.array(case.video.frames)
    depth = np.array(case.video.depth)
    frames[cut:] = case.observation.rgb
    depth[cut:] = case.observation.depth
    video = Video(frames=frames, fps=case.video.fps, depth=depth, provenance=case.video.provenance)
    track = _target_track(ctx.build().track(video, case.observation, case.task), case, "vanishing square")
    require(track.num_frames == T, f"{track.num_frames} poses for {T} frames")
    seen, lost = track.confidence[:cut].mean(), track.confidence[cut:].mean()
    require(lost < seen, f"mean confidence {lost:.3f} while the target is gone is not below {seen:.3f} while it is seen")


@contract(Kind.TRACKER, requires={"rgbd_tracking"})
def recovers_synthetic_motion(ctx: CheckContext) -> None:
    """On the RGB-D square video the target's positions are within 2 cm of the truth on every
    frame (the square is fully visible throughout); orientation is not judged."""
    case = _case()
    track = _target_track(ctx.build().track(case.video, case.observation, case.task), case, "square video")
    require(track.num_frames == case.path_W.shape[0], f"{track.num_frames} poses for {case.path_W.shape[0]} frames")
    error = np.linalg.norm(track.poses_W[:, :3] - case.path_W, axis=1)
    worst = int(np.argmax(error))
    require(
        error[worst] <= RECOVERY_TOLERANCE_M,
        f"position error {error[worst] * 100:.1f} cm at frame {worst} exceeds {RECOVERY_TOLERANCE_M * 100:.0f} cm "
        f"(median {np.median(error) * 100:.1f} cm)",
    )
