"""The TemporalSegmenter contract tests itself on its tiny demonstrations: the honest fake passes,
every check has a broken fake that fails exactly it, and the fixtures are what they claim."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.demos import load_demo, load_truth, save_demo
from caster_core.geometry import compose_poses, invert_pose
from caster_core.plugin import Kind
from caster_core.testing import check_plugin, checks_for
from caster_core.testing.demo_fixtures import CLOSING_S, DEMO_VARIANTS, OPEN_WIDTH_M, tiny_demonstration
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fakes.broken import BROKEN_SPECS, INTENDED_FAILURES
from caster_core.testing.fakes.temporal import FAKE_TEMPORAL_SEGMENTER, command_events

TEMPORAL_BROKEN = [s for s in BROKEN_SPECS if s.kind == Kind.TEMPORAL_SEGMENTER]


def test_the_honest_fake_passes_every_check_quickly() -> None:
    report = check_plugin(FAKE_TEMPORAL_SEGMENTER)
    own = [r.check for r in report.results if r.check.startswith("temporal_segmenter.")]
    assert len(own) >= 6
    assert report.passed, [(r.check, r.message) for r in report.failed]
    assert all(r.duration_s < 1.0 for r in report.results), [(r.check, r.duration_s) for r in report.results]
    assert FAKE_TEMPORAL_SEGMENTER in fake_specs()


def test_every_temporal_check_has_exactly_one_broken_fake() -> None:
    checks = {c.name for c in checks_for(FAKE_TEMPORAL_SEGMENTER) if c.kind == Kind.TEMPORAL_SEGMENTER}
    intended = [INTENDED_FAILURES[s.name] for s in TEMPORAL_BROKEN]
    assert sorted(intended) == sorted(checks)


@pytest.mark.parametrize("spec", TEMPORAL_BROKEN, ids=lambda s: s.name)
def test_broken_fake_fails_exactly_its_check(spec) -> None:  # noqa: ANN001 - a PluginSpec
    report = check_plugin(spec)
    assert [r.check for r in report.failed] == [INTENDED_FAILURES[spec.name]], [(r.check, r.message) for r in report.failed]


@pytest.mark.parametrize("variant", DEMO_VARIANTS)
def test_the_fixture_truth_follows_the_boundary_convention(variant: str) -> None:
    demo, truth = tiny_demonstration(variant)
    T = demo.num_frames
    assert truth.object_poses.shape == (T, len(truth.object_names), 7)
    assert truth.segmentation["front"].shape == demo.cameras[0].depth.shape
    if variant in ("no_grasp", "missed_grasp"):
        assert truth.segments == ()
        assert (demo.gripper_targets > 0.5).any() == (variant == "missed_grasp")
        return
    segments = truth.segments
    assert [s.name for s in segments] == ["pick", "place"] * (len(segments) // 2)
    assert segments[0].start == 0 and segments[-1].end == T
    assert all(a.end == b.start for a, b in zip(segments, segments[1:]))
    events = command_events(demo.gripper_targets)
    for (close, open_), pick, place in zip(events, segments[::2], segments[1::2], strict=True):
        # A pick ends where the fingers finished closing; a place where they finished opening.
        assert pick.end == int(np.ceil(close + CLOSING_S * demo.fps - 1e-9))
        assert abs(demo.gripper_width[pick.end] - demo.gripper_width[pick.end + 5]) < 1e-3
        assert demo.gripper_width[pick.end] < OPEN_WIDTH_M - 0.02
        if place.end < T:
            assert place.end == int(np.ceil(open_ + CLOSING_S * demo.fps - 1e-9))
            assert abs(demo.gripper_width[place.end] - OPEN_WIDTH_M) < 1e-3
        assert place.anchor == place.entities[-1] and pick.entities == (place.entities[0],)


def test_a_held_object_follows_the_tcp_and_is_seen_moving() -> None:
    demo, truth = tiny_demonstration("pick_place")
    grasp, release = truth.segments[0].end, truth.segments[1].end
    m = truth.object_names.index("block")
    X_TO = compose_poses(invert_pose(demo.ee_poses[grasp]), truth.object_poses[grasp, m])
    middle = (grasp + release) // 2
    carried = compose_poses(demo.ee_poses[middle], X_TO)
    assert np.allclose(carried, truth.object_poses[middle, m], atol=1e-9)
    assert np.allclose(truth.object_poses[-1, m, :3], [0.50, 0.15, 0.065], atol=1e-3)  # on the bowl
    camera = demo.cameras[0]
    label = truth.labels_order.index("block") + 1
    first, last = (np.argwhere(truth.segmentation["front"][p] == label).mean(axis=0) for p in (0, len(camera.frame_indices) - 1))
    assert np.linalg.norm(first - last) > 3.0  # pixels


def test_the_fixture_is_deterministic_and_seeded() -> None:
    a, _ = tiny_demonstration("two_picks", seed=3)
    b, _ = tiny_demonstration.__wrapped__("two_picks", seed=3)
    assert np.array_equal(a.joint_torques, b.joint_torques) and np.array_equal(a.cameras[0].rgb, b.cameras[0].rgb)
    c, _ = tiny_demonstration("two_picks", seed=4)
    assert a.num_frames != c.num_frames or not np.array_equal(a.gripper_width, c.gripper_width)
    with pytest.raises(ValueError, match="unknown demo variant"):
        tiny_demonstration("juggle")


def test_the_fixture_round_trips_through_a_demo_folder(tmp_path) -> None:  # noqa: ANN001 - pytest's tmp_path
    demo, truth = tiny_demonstration("two_picks")
    save_demo(tmp_path / "demo", demo, truth)
    again, truth_again = load_demo(tmp_path / "demo"), load_truth(tmp_path / "demo")
    assert np.array_equal(again.gripper_width, demo.gripper_width) and again.task == demo.task
    assert truth_again.segments == truth.segments
    assert [s.key for s in truth.segments] == ["pick[block]", "place[block,bowl]", "pick[mug]", "place[mug,coaster]"]
