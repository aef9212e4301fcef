"""The VideoGenerator checks catch what they claim to: each deliberately broken wrapper around
``files`` fails exactly its own check and passes every other one."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
import pytest

from caster_core.testing import check_plugin
from caster_core.types import Video
from caster_video_io.files import FilesVideoGenerator
from caster_video_io.specs import FILES, FilesConfig


class Broken:
    """``files`` with one flaw, applied to each returned video by :meth:`spoil`."""

    def __init__(self, config: FilesConfig) -> None:
        self.inner = FilesVideoGenerator(config)
        self.calls = itertools.count()

    def generate(self, task: Any, observation: Any, seed: int, num_frames: int, fps: float) -> Video:
        return self.spoil(self.inner.generate(task, observation, seed, num_frames, fps), seed)

    def spoil(self, video: Video, seed: int) -> Video:
        """The flawed video; flaws that live in ``generate`` leave it as it is."""
        return video


class DropsLastFrame(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        depth = None if video.depth is None else video.depth[:-1]
        return Video(video.frames[:-1], video.fps, depth, video.provenance)


class DifferentEachCall(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        frames = video.frames.copy()
        frames[0, 0, 0, 0] = (int(frames[0, 0, 0, 0]) + 1 + next(self.calls)) % 256  # never the same twice
        return Video(frames, video.fps, video.depth, video.provenance)


class NumpyInProvenance(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        return Video(video.frames, video.fps, video.depth, {**video.provenance, "seed": np.int64(seed)})


class AnonymousProvenance(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        return Video(video.frames, video.fps, video.depth, {**video.provenance, "generator": "something"})


class NegativeDepth(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        depth = np.full(video.frames.shape[:3], -1.0, dtype=np.float32)
        return Video(video.frames, video.fps, depth, video.provenance)


class NaNDepth(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        depth = np.full(video.frames.shape[:3], np.nan, dtype=np.float32)
        return Video(video.frames, video.fps, depth, video.provenance)


class AcceptsBadRequests(Broken):
    def generate(self, task: Any, observation: Any, seed: int, num_frames: int, fps: float) -> Video:
        fixed_fps = fps if fps > 0 else 24.0
        return self.inner.generate(task, observation, seed, max(num_frames, 1), fixed_fps)


class WrongErrorForBadRequests(Broken):
    def generate(self, task: Any, observation: Any, seed: int, num_frames: int, fps: float) -> Video:
        if num_frames < 1:
            raise ValueError("num_frames must be positive")
        return self.inner.generate(task, observation, seed, num_frames, fps)


class IgnoresObservationSize(Broken):
    def generate(self, task: Any, observation: Any, seed: int, num_frames: int, fps: float) -> Video:
        from caster_core.testing.fixtures import tiny_observation

        return self.inner.generate(task, tiny_observation(), seed, num_frames, fps)


class ReportsOtherFps(Broken):
    def spoil(self, video: Video, seed: int) -> Video:
        return Video(video.frames, 24.0, video.depth, video.provenance)


@pytest.mark.parametrize(
    "broken, failing",
    [
        (DropsLastFrame, "video_generator.output_matches_request"),
        (IgnoresObservationSize, "video_generator.output_matches_request"),
        (ReportsOtherFps, "video_generator.output_matches_request"),
        (DifferentEachCall, "video_generator.deterministic_per_seed"),
        (NumpyInProvenance, "video_generator.provenance_names_generator"),
        (AnonymousProvenance, "video_generator.provenance_names_generator"),
        (NegativeDepth, "video_generator.depth_is_valid_when_present"),
        (NaNDepth, "video_generator.depth_is_valid_when_present"),
        (AcceptsBadRequests, "video_generator.rejects_bad_requests"),
        (WrongErrorForBadRequests, "video_generator.rejects_bad_requests"),
    ],
)
def test_a_broken_generator_fails_exactly_its_check(broken: type[Broken], failing: str) -> None:
    report = check_plugin(dataclasses.replace(FILES, factory=broken))
    assert [r.check for r in report.failed] == [failing], [(r.check, r.message) for r in report.failed]


def test_the_real_generator_passes_every_check() -> None:
    report = check_plugin(FILES)
    assert report.passed, [(r.check, r.message) for r in report.failed]
    assert len([r for r in report.results if r.check.startswith("video_generator.")]) == 5
