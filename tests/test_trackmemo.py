"""caster_core.trackmemo: a video is tracked once per tracker config, and only while it is the
same video, observation and task."""

from __future__ import annotations

import pytest

from caster_core import trackmemo
from caster_core.testing.fakes.perception import FakeTracker, FakeTrackerConfig
from caster_core.testing.fakes.video import FakeVideoGenerator, FakeVideoGeneratorConfig
from caster_core.testing.fixtures import tiny_observation, tiny_task


class CountingTracker(FakeTracker):
    def __init__(self, config: FakeTrackerConfig) -> None:
        super().__init__(config)
        self.calls = 0

    def track(self, video, observation, task):  # noqa: ANN001, ANN201
        self.calls += 1
        return super().track(video, observation, task)


@pytest.fixture(autouse=True)
def empty_memo():  # noqa: ANN201
    trackmemo.clear()
    yield
    trackmemo.clear()


@pytest.fixture
def inputs():  # noqa: ANN201
    task, observation = tiny_task(), tiny_observation()
    video = FakeVideoGenerator(FakeVideoGeneratorConfig()).generate(task, observation, 0, 24, 24.0)
    return video, observation, task


def test_the_same_ask_is_tracked_once_and_gets_equal_tracks(inputs) -> None:  # noqa: ANN001
    config = FakeTrackerConfig()
    tracker = CountingTracker(config)
    first = trackmemo.track(tracker, "fake_tracker", config, *inputs)
    second = trackmemo.track(CountingTracker(config), "fake_tracker", FakeTrackerConfig(), *inputs)
    assert tracker.calls == 1
    assert second == first and second is not first  # a fresh mapping over the same frozen tracks


@pytest.mark.parametrize("change", ["config", "name", "video", "observation", "task"])
def test_any_other_ask_is_tracked_again(inputs, change: str) -> None:  # noqa: ANN001
    video, observation, task = inputs
    config = FakeTrackerConfig()
    trackmemo.track(CountingTracker(config), "fake_tracker", config, video, observation, task)
    name = "other_tracker" if change == "name" else "fake_tracker"
    if change == "config":
        config = FakeTrackerConfig(tolerance=31)
    if change == "video":  # equal content, another object: e.g. a video with estimated depth
        video = FakeVideoGenerator(FakeVideoGeneratorConfig()).generate(task, observation, 0, 24, 24.0)
    if change == "observation":
        observation = tiny_observation()
    if change == "task":
        task = task.model_copy(update={"horizon_s": task.horizon_s / 2})
    tracker = CountingTracker(config)
    trackmemo.track(tracker, name, config, video, observation, task)
    assert tracker.calls == 1


def test_the_memo_is_bounded(inputs) -> None:  # noqa: ANN001
    _, observation, task = inputs
    generator = FakeVideoGenerator(FakeVideoGeneratorConfig())
    videos = [generator.generate(task, observation, s, 24, 24.0) for s in range(trackmemo.MEMO_SIZE + 1)]
    config = FakeTrackerConfig()
    for video in videos:
        trackmemo.track(CountingTracker(config), "fake_tracker", config, video, observation, task)
    tracker = CountingTracker(config)
    trackmemo.track(tracker, "fake_tracker", config, videos[0], observation, task)  # the oldest was dropped
    assert tracker.calls == 1
