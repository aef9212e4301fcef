"""A video of another size than its picture, as an image-to-video model returns one (the picture
resized to the model's size), gives the same frames and the same track through the documented
Python route (docs/trackers/rigid_flow.md) and through the pipeline's ``files`` generator."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from caster_core.registry import Registry
from caster_core.standardize import standardize_video
from caster_core.types import Video
from caster_core.videofile import read_video, write_mp4

pytest.importorskip("caster_vision")
pytest.importorskip("caster_video_io")

from caster_vision.evaluation import scripted_case, track_errors  # noqa: E402

MODEL_SIZE = (960, 544)  # 16:9-ish, a video model's size; the picture is 640 x 480 (4:3)


def test_a_stretched_video_tracks_alike_through_both_routes(tmp_path: Path) -> None:
    case = scripted_case("block_in_basket", 0, 640, 480, 49)
    stretched = np.stack([cv2.resize(f, MODEL_SIZE, interpolation=cv2.INTER_LINEAR) for f in case.video.frames])
    write_mp4(tmp_path / "generated.mp4", stretched, case.video.fps)
    registry = Registry.discover()
    tracker = registry.create("tracker", "rigid_flow")
    target = case.task.targets[0]

    # the Python route of docs/trackers/rigid_flow.md
    frames, fps = read_video(tmp_path / "generated.mp4")
    height, width = case.observation.rgb.shape[:2]
    frames, _ = standardize_video(frames, fps, len(frames), fps, (width, height), space_mode="stretch")
    by_hand = tracker.track(Video(frames=frames, fps=fps), case.observation, case.task)[target]

    # the pipeline's route: the files generator with its defaults
    generator = registry.create("video_generator", "files", {"paths": [str(tmp_path / "generated.mp4")]})
    video = generator.generate(case.task, case.observation, 0, len(frames), fps)
    assert video.provenance["space_mode"] == "stretch" and video.provenance["source_size"] == list(MODEL_SIZE)
    np.testing.assert_array_equal(video.frames, frames)
    piped = tracker.track(video, case.observation, case.task)[target]

    np.testing.assert_array_equal(piped.poses_W, by_hand.poses_W)
    np.testing.assert_array_equal(piped.confidence, by_hand.confidence)
    assert track_errors(piped, case.truth, target)[0][0] < 0.01  # frame 0 starts on the object

    # stretching back is what puts each pixel where the picture has it; a centre crop shifts them
    cropped, _ = standardize_video(read_video(tmp_path / "generated.mp4")[0], fps, len(frames), fps, (width, height),
                                   space_mode="crop")
    original = case.video.frames.astype(np.int16)
    stretch_error = float(np.abs(frames.astype(np.int16) - original).mean())
    crop_error = float(np.abs(cropped.astype(np.int16) - original).mean())
    assert stretch_error < 3.0 and crop_error > 2 * stretch_error, (stretch_error, crop_error)
