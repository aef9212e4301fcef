"""The ``contact`` TemporalSegmenter on the tiny scripted demonstrations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from caster_core.demos import CameraStream, Demonstration
from caster_core.errors import BadInputError, ConfigError
from caster_core.testing.demo_fixtures import tiny_demonstration
from caster_temporal.contact import ContactSegmenter
from caster_temporal.signals import gripper_actions, moving_average
from caster_temporal.specs import CONTACT, ContactConfig


def segmenter(**fields: object) -> ContactSegmenter:
    return CONTACT.create(fields)


def truncated(demo: Demonstration, frames: int) -> Demonstration:
    """The first ``frames`` clock frames of ``demo``."""
    cameras = []
    for c in demo.cameras:
        keep = c.frame_indices < frames
        cameras.append(CameraStream(c.name, c.frame_indices[keep], c.rgb[keep], c.depth[keep], c.intrinsics, c.X_WC))
    signals = {name: getattr(demo, name)[:frames] for name in
               ("joint_positions", "joint_torques", "gripper_width", "ee_poses", "joint_targets", "gripper_targets")}
    return dataclasses.replace(demo, cameras=tuple(cameras), **signals)


@pytest.mark.parametrize("variant", ["pick_place", "two_picks"])
@pytest.mark.parametrize(("fps", "stride"), [(24.0, 4), (10.0, 2), (30.0, 5)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_skills_and_boundaries_match_the_truth(variant: str, fps: float, stride: int, seed: int) -> None:
    demo, truth = tiny_demonstration(variant, fps, stride, seed)
    segments = segmenter().segment(demo, demo.task.object_descriptions())
    assert [(s.key, s.anchor) for s in segments] == [(s.key, s.anchor) for s in truth.segments]
    for got, true in zip(segments, truth.segments, strict=True):
        assert abs(got.start - true.start) / fps <= 0.15 and abs(got.end - true.end) / fps <= 0.15, (got, true)
    assert segments[0].start == 0 and segments[-1].end == demo.num_frames
    assert all(a.end == b.start for a, b in zip(segments, segments[1:]))


@pytest.mark.parametrize("variant", ["no_grasp", "missed_grasp"])
def test_no_grasp_and_a_missed_grasp_give_nothing(variant: str) -> None:
    demo, _ = tiny_demonstration(variant)
    assert segmenter().segment(demo, demo.task.object_descriptions()) == ()
    actions = gripper_actions(demo, ContactConfig())
    assert [a.held for a in actions] == ([] if variant == "no_grasp" else [False])


def test_a_fixed_object_is_a_place_target_and_the_carried_pose_is_used() -> None:
    demo, _ = tiny_demonstration("two_picks")
    segments = segmenter().segment(demo, demo.task.object_descriptions())
    # The mug is picked where it stood at the start, the block where it was put (in the bowl).
    assert [s.key for s in segments] == ["pick[block]", "place[block,bowl]", "pick[mug]", "place[mug,coaster]"]
    assert segments[-1].anchor == "coaster"


def test_objects_not_given_are_never_named() -> None:
    demo, _ = tiny_demonstration("two_picks")
    objects = {n: d for n, d in demo.task.object_descriptions().items() if n not in ("mug", "coaster")}
    segments = segmenter().segment(demo, objects)
    assert [s.key for s in segments] == ["pick[block]", "place[block,bowl]"]
    # Without the bowl the block's place goes to the nearest object left.
    segments = segmenter().segment(demo, {"block": "a red block", "mug": "a mug", "giraffe": "not in the scene"})
    assert [s.key for s in segments[:2]] == ["pick[block]", "place[block,mug]"]


def test_a_grasp_never_released_is_a_pick_only() -> None:
    demo, truth = tiny_demonstration("pick_place")
    held = truncated(demo, truth.segments[0].end + 40)
    segments = segmenter().segment(held, held.task.object_descriptions())
    assert [s.key for s in segments] == ["pick[block]"]
    assert abs(segments[0].end - truth.segments[0].end) <= 3


def test_the_torque_moves_a_boundary_only_forward_and_only_so_far() -> None:
    demo, _ = tiny_demonstration("pick_place", 50.0, 10)
    width_only = segmenter(max_settle_s=0.0).segment(demo, demo.task.object_descriptions())
    with_torque = segmenter().segment(demo, demo.task.object_descriptions())
    for a, b in zip(width_only, with_torque, strict=True):
        assert 0 <= b.end - a.end <= round(0.3 * 50) or b.end == demo.num_frames


def test_a_given_open_width_is_used() -> None:
    demo, _ = tiny_demonstration("pick_place")
    objects = demo.task.object_descriptions()
    assert segmenter(open_width_m=0.08).segment(demo, objects) == segmenter().segment(demo, objects)
    # Told the gripper opens to 10 cm, it sees one closed stretch from the start, settled
    # far from every object: a grasp of nothing, no skill.
    assert segmenter(open_width_m=0.1).segment(demo, objects) == ()


def test_a_hysteresis_the_wrong_way_round_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="open_margin_m"):
        CONTACT.validate_config({"close_margin_m": 0.002, "open_margin_m": 0.003})


def test_non_finite_signals_are_a_clear_error() -> None:
    demo, _ = tiny_demonstration("pick_place")
    width = np.array(demo.gripper_width)
    width[17] = np.nan
    with pytest.raises(BadInputError, match="gripper_width is not finite at frame 17"):
        segmenter().segment(dataclasses.replace(demo, gripper_width=width), demo.task.object_descriptions())


def test_moving_average_keeps_constants_and_length() -> None:
    assert np.allclose(moving_average(np.full(7, 2.0), 5), 2.0)
    assert moving_average(np.arange(3.0), 9).shape == (3,)
    assert np.array_equal(moving_average(np.arange(4.0), 1), np.arange(4.0))


def test_a_handle_turns_the_hinge_it_hangs_on() -> None:
    from caster_core.geometry import matrix_to_pose, pose_to_matrix, quat_from_rotvec, quat_to_matrix
    from caster_core.scene import HingeSpec, ObjectSpec, SceneSpec, TableSpec
    from caster_temporal.entities import SceneObjects

    def box(name: str, pose: tuple[float, ...], **more: object) -> ObjectSpec:
        return ObjectSpec(name=name, shape={"type": "box", "size": (0.1, 0.1, 0.1)}, pose=pose, **more)

    door_hinge = HingeSpec(parent="cabinet", axis=(0.0, 0.0, 1.0), anchor=(-0.05, 0.05, 0.0), range_rad=(0.0, 1.7))
    handle_play = HingeSpec(parent="door", axis=(1.0, 0.0, 0.0), anchor=(0.0, 0.0, 0.0), range_rad=(-0.005, 0.005))
    scene = SceneSpec(table=TableSpec(size=(1.0, 1.0), center=(0.5, 0.0)), objects=(
        box("cabinet", (0.6, 0.0, 0.05, 1, 0, 0, 0), fixed=True),
        box("door", (0.5, 0.0, 0.05, 1, 0, 0, 0), attached=door_hinge),
        box("handle", (0.45, -0.03, 0.05, 1, 0, 0, 0), attached=handle_play),
        box("cube", (0.3, 0.2, 0.05, 1, 0, 0, 0)),
    ))
    objects = SceneObjects(scene, ["cabinet", "door", "handle", "cube"])
    assert objects.articulation("handle") == ("door", "cabinet") == objects.articulation("door")
    assert objects.articulation("cube") is None and objects.articulation("cabinet") is None
    grasp = np.array([0.44, -0.03, 0.05, 1.0, 0.0, 0.0, 0.0])
    turned = pose_to_matrix(grasp)
    turned[:3, :3] = quat_to_matrix(quat_from_rotvec([0.0, 0.0, 0.6])) @ turned[:3, :3]
    assert objects.turn("door", grasp, matrix_to_pose(turned)) == pytest.approx(0.6)
    handle_before = objects.poses["handle"].copy()
    objects.set_angle("door", 2.5)  # past the range: held at its end
    assert objects.angles["door"] == 1.7
    assert not np.allclose(objects.poses["handle"], handle_before)  # the handle went with its door
    assert np.allclose(objects.poses["cube"][:3, 3], [0.3, 0.2, 0.05])
