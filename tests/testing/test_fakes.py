"""Behaviour of the fakes beyond their contracts: the tracker recovers the generator's truth,
and the toy simulator grasps, carries, collides and stays restorable."""

from __future__ import annotations

import time

import numpy as np
import pytest

from caster_core.errors import BadInputError, UnknownPluginError
from caster_core.specs import BoxShape, ObjectSpec, SceneSpec
from caster_core.testing.fakes.features import FAKE_FEATURE_EXTRACTOR
from caster_core.testing.fakes.perception import (
    FAKE_DEPTH_ESTIMATOR,
    FAKE_SEGMENTER,
    FAKE_TRACKER,
)
from caster_core.testing.fakes.simulator import FAKE_SIMULATOR
from caster_core.testing.fakes.tasks import (
    FAKE_RELATION_PROPOSER,
    FAKE_TASK_SUITE,
    FAKE_TWIN_BUILDER,
)
from caster_core.testing.fakes.validator import FAKE_VALIDATOR
from caster_core.testing.fakes.video import FAKE_VIDEO_GENERATOR
from caster_core.testing.fixtures import tiny_observation, tiny_scene, tiny_task
from caster_core.testing.synthetic import (
    poses_over_time,
    project,
    render_scene,
    square_masks,
)
from caster_core.types import Relation, Video

FPS = 24.0


def _generated(seed: int, num_frames: int = 24) -> tuple[Video, np.ndarray]:
    task = tiny_task()
    observation = render_scene(task.scene, "front", texture_seed=seed)
    video = FAKE_VIDEO_GENERATOR.create().generate(task, observation, seed, num_frames, FPS)
    return video, np.array(video.provenance["path_W"])


# --- video generator and tracker --------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_tracker_recovers_generator_ground_truth(seed: int) -> None:
    task = tiny_task()
    observation = render_scene(task.scene, "front", texture_seed=seed)
    video = FAKE_VIDEO_GENERATOR.create().generate(task, observation, seed, 24, FPS)
    truth = np.array(video.provenance["path_W"])
    track = FAKE_TRACKER.create().track(video, observation, task)["block"]
    error = np.linalg.norm(track.poses_W[:, :3] - truth, axis=1)
    assert error.max() < 0.015, error.max()
    assert track.visibility.all() and np.all(track.confidence == 1.0)
    np.testing.assert_array_equal(track.poses_W[:, 3:], np.tile([1.0, 0, 0, 0], (24, 1)))


def test_generator_path_goes_from_target_to_context_lifted_and_seeded() -> None:
    video, path = _generated(seed=3)
    again, same = _generated(seed=3)
    _, other = _generated(seed=4)
    np.testing.assert_array_equal(video.frames, again.frames)
    np.testing.assert_array_equal(path, same)
    assert not np.allclose(path, other)
    scene = {o.name: np.array(o.pose[:3]) for o in tiny_scene().objects}
    np.testing.assert_allclose(path[0], scene["block"])
    np.testing.assert_allclose(path[-1], scene["bowl"])
    assert path[:, 2].max() > scene["block"][2] + 0.05
    assert video.provenance["generator"] == "fake_video" and video.provenance["seed"] == 3


def test_generator_draws_square_with_its_depth() -> None:
    video, path = _generated(seed=0, num_frames=6)
    observation = render_scene(tiny_task().scene, "front", texture_seed=0)
    masks = square_masks(video.frames)
    uv, z = project(path, observation.intrinsics, observation.X_WC)
    for t in range(6):
        rows, cols = np.nonzero(masks[t])
        assert abs(cols.mean() - uv[t, 0]) <= 0.5 and abs(rows.mean() - uv[t, 1]) <= 0.5
        np.testing.assert_allclose(video.depth[t][masks[t]], z[t], rtol=1e-6)
        np.testing.assert_array_equal(video.depth[t][~masks[t]], observation.depth[~masks[t]])


def test_generator_delay_and_partial_view() -> None:
    generator = FAKE_VIDEO_GENERATOR.create({"delay_s": 0.05})
    start = time.perf_counter()
    video = generator.generate(tiny_task(), tiny_observation(), 0, 12, FPS)
    assert time.perf_counter() - start >= 0.05
    # The tiny observation looks above the block: the square shows only while it is lifted.
    seen = square_masks(video.frames).any(axis=(1, 2))
    assert not seen[0] and seen.any()
    np.testing.assert_array_equal(video.frames[0], tiny_observation().rgb)


def test_tracker_holds_pose_when_lost_and_scene_pose_before_first_sighting() -> None:
    task = tiny_task()
    observation = render_scene(task.scene, "front", texture_seed=0)
    video, truth = _generated(seed=0, num_frames=12)
    frames = np.array(video.frames)
    frames[:2] = observation.rgb
    frames[8:] = observation.rgb
    track = FAKE_TRACKER.create().track(Video(frames=frames, fps=FPS, depth=video.depth), observation, task)["block"]
    np.testing.assert_array_equal(track.poses_W[:2, :3], np.tile(tiny_scene().objects[0].pose[:3], (2, 1)))
    np.testing.assert_array_equal(track.confidence[:2], 0.0)
    np.testing.assert_array_equal(track.poses_W[8:], np.tile(track.poses_W[7], (4, 1)))
    np.testing.assert_array_equal(track.confidence[8:], 0.1)
    assert track.visibility.tolist() == [False] * 2 + [True] * 6 + [False] * 4
    with pytest.raises(BadInputError, match="64x48"):
        FAKE_TRACKER.create().track(video, tiny_observation(width=48, height=64), task)


# --- validator, depth, segmenter, twin --------------------------------------------------------


def test_validator_scores_seen_moving_square() -> None:
    video, _ = _generated(seed=1)
    still = Video(frames=np.repeat(video.frames[:1], 5, axis=0), fps=FPS)
    observation = render_scene(tiny_scene(), "front", texture_seed=1)
    blank = Video(frames=np.repeat(observation.rgb[None], 5, axis=0), fps=FPS)
    validator = FAKE_VALIDATOR.create()
    task = tiny_task()
    assert validator.validate(video, task, observation).score == 1.0 and validator.validate(video, task, observation).passed
    assert validator.validate(still, task, observation).score == 0.0
    verdict = validator.validate(blank, task, observation)
    assert verdict.score == 0.0 and not verdict.passed and "never seen" in verdict.reasons[0]


def test_depth_estimator_passes_depth_through_or_is_constant() -> None:
    video, _ = _generated(seed=0, num_frames=4)
    estimator = FAKE_DEPTH_ESTIMATOR.create({"constant_depth_m": 2.0})
    np.testing.assert_array_equal(estimator.estimate(video), video.depth)
    constant = estimator.estimate(Video(frames=video.frames, fps=FPS))
    assert constant.dtype == np.float32 and np.all(constant == 2.0)


def test_segmenter_and_twin_builder_recover_rendered_scene() -> None:
    scene = tiny_scene()
    observation = render_scene(scene, "front", texture_seed=0)
    masks = FAKE_SEGMENTER.create().segment(observation, [*scene.object_names(), "ghost"])
    for index, name in observation.labels.items():
        np.testing.assert_array_equal(masks[name], observation.segmentation == index)
    assert not masks["ghost"].any()
    assert not any(m.any() for m in FAKE_SEGMENTER.create().segment(tiny_observation(), ["block"]).values())
    built = FAKE_TWIN_BUILDER.create().build(observation, masks)
    assert built.object_names() == scene.object_names()
    for obj, truth in zip(built.objects, scene.objects, strict=True):
        assert np.linalg.norm(np.subtract(obj.pose[:3], truth.pose[:3])) < 0.01
    bowl = built.objects[1]
    assert 0.12 < bowl.shape.size[0] < 0.2  # the bowl is 16 cm across
    assert built.cameras[0].name == "observation"


# --- tasks, relations, features ---------------------------------------------------------------


def test_task_suite_and_relations() -> None:
    suite = FAKE_TASK_SUITE.create()
    assert suite.names() == ("tiny_block_in_bowl",)
    assert suite.load("tiny_block_in_bowl") == tiny_task()
    with pytest.raises(UnknownPluginError) as error:
        suite.load("tiny_block_in_bowel")
    assert "did you mean 'tiny_block_in_bowl'" in error.value.hint
    proposer = FAKE_RELATION_PROPOSER.create()
    assert proposer.propose(tiny_task()) == (Relation("block", "bowl", ("x", "y", "z")),)
    bare = tiny_task().model_copy(update={"relations": (), "context": ()})
    assert FAKE_RELATION_PROPOSER.create({"dimensions": ["z"]}).propose(bare) == (Relation("block", None, ("z",)),)


def test_feature_extractor_fits_median_of_tracked_videos() -> None:
    task = tiny_task()
    tracker, extractor = FAKE_TRACKER.create(), FAKE_FEATURE_EXTRACTOR.create()
    tracks, truths = [], []
    for seed in range(3):
        video, truth = _generated(seed, num_frames=16)
        tracks.append(tracker.track(video, render_scene(task.scene, "front", texture_seed=seed), task))
        truths.append(truth)
    reference = extractor.fit(tracks, task)
    bowl = np.array(task.scene.objects[1].pose[:3])
    np.testing.assert_allclose(reference.reference, np.median(np.stack(truths), axis=0) - bowl, atol=0.015)
    assert reference.metadata["layout"] == ["block-bowl.x", "block-bowl.y", "block-bowl.z"]
    np.testing.assert_array_equal(reference.weights, np.ones(16))
    names, poses = poses_over_time(task.scene, tracks[0], 16)
    np.testing.assert_allclose(extractor.features(poses[None], names, reference)[0, -1], 0.0, atol=0.015)
    with pytest.raises(BadInputError, match="block"):
        extractor.fit([{"bowl": tracks[0]["block"]}], task)


# --- simulator --------------------------------------------------------------------------------

BLOCK = np.array([0.45, -0.10, 0.025])
BOWL = np.array([0.50, 0.15, 0.02])
MUG = np.array([0.65, 0.0, 0.05])


def _loaded():  # noqa: ANN202 - a FakeSimulator
    simulator = FAKE_SIMULATOR.create()
    simulator.load(tiny_scene())
    return simulator


def _pick_and_place(grasp_height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Tool to the block (+ grasp_height), close, lift, over to the bowl, open: (1, 60, 3), (1, 60)."""
    q, g = np.zeros((1, 60, 3)), np.zeros((1, 60))
    q[0, :20] = BLOCK + [0, 0, grasp_height]
    q[0, 20:30] = BLOCK + [0, 0, 0.15]
    q[0, 30:] = BOWL + [0, 0, 0.05]
    g[0, 18:50] = 1.0
    return q, g


def test_simulator_grasps_carries_and_releases() -> None:
    result = _loaded().rollout(*_pick_and_place(), FPS)
    block, bowl, mug = (result.object_poses[0, :, i, :3] for i in range(3))
    np.testing.assert_allclose(block[0], BLOCK)
    np.testing.assert_allclose(block[-1], BOWL + [0, 0, 0.05])  # carried, then dropped where released
    np.testing.assert_array_equal(block[50:], np.tile(block[49], (10, 1)))
    np.testing.assert_array_equal(mug, np.tile(MUG, (60, 1)))
    np.testing.assert_array_equal(bowl, np.tile(BOWL, (60, 1)))
    assert result.peak_contact_force_n[0, 2] == 0.0  # the mug is never touched
    np.testing.assert_array_equal(result.joint_positions[0], result.ee_poses[0, :, :3])


def test_simulator_does_not_grasp_beyond_five_centimetres() -> None:
    result = _loaded().rollout(*_pick_and_place(grasp_height=0.06), FPS)
    np.testing.assert_array_equal(result.object_poses[0, :, 0, :3], np.tile(BLOCK, (60, 1)))


def test_contact_force_grows_with_speed_through_an_object() -> None:
    simulator = _loaded()
    path = np.linspace(MUG - [0, 0.2, 0], MUG + [0, 0.2, 0], 48)  # 0.4 m through the mug
    approach = np.tile(path[:1], (24, 1))  # 24 frames to get from home to the start
    slow = simulator.rollout(np.concatenate([approach, path])[None], np.zeros((1, 72)), FPS)  # 0.2 m/s
    fast = simulator.rollout(np.concatenate([approach, path[::4]])[None], np.zeros((1, 36)), FPS)  # 0.8 m/s
    assert slow.peak_contact_force_n[0, 2] == pytest.approx(50.0 * 0.4 / 47 * FPS)
    assert fast.peak_contact_force_n[0, 2] > 3 * slow.peak_contact_force_n[0, 2]
    assert slow.peak_contact_force_n[0, :2].tolist() == [0.0, 0.0]


def test_joint_limit_margin_and_unstable_rows() -> None:
    simulator = _loaded()
    q = np.tile(np.array([0.3, 0.0, 0.4]), (3, 20, 1))
    q[1, 2:] = [0.3, 0.0, 0.9]  # 10 cm above the box, reached after 12 frames at 1 m/s
    q[2, 3, 0] = np.inf
    result = simulator.rollout(q, np.zeros((3, 20)), FPS)
    assert result.joint_limit_margin[0] == pytest.approx(0.4)
    assert result.joint_limit_margin[1] == pytest.approx(-0.1)
    assert result.unstable.tolist() == [False, False, True]
    assert np.isnan(result.object_poses[2]).all() and np.isfinite(result.object_poses[:2]).all()


def test_snapshot_restore_and_render_follow_the_state() -> None:
    simulator = _loaded()
    state = simulator.snapshot()
    moved = tiny_scene().model_copy(update={"objects": tuple(
        o.model_copy(update={"pose": (o.pose[0] - 0.1, *o.pose[1:])}) for o in tiny_scene().objects
    )})
    simulator.load(moved)
    before = simulator.render("front")
    fresh = FAKE_SIMULATOR.create()
    fresh.restore(state)
    assert fresh.object_names == ("block", "bowl", "mug")
    after = fresh.render("front")
    np.testing.assert_array_equal(after.segmentation, render_scene(tiny_scene(), "front").segmentation)
    assert not np.array_equal(before.segmentation, after.segmentation)
    with pytest.raises(BadInputError):
        fresh.restore(b"not a snapshot")
    with pytest.raises(BadInputError, match="load"):
        FAKE_SIMULATOR.create().rollout(np.zeros((1, 2, 3)), np.zeros((1, 2)), FPS)
    with pytest.raises(BadInputError, match="front"):
        fresh.render("top")


def test_fixed_objects_are_neither_reported_nor_grasped() -> None:
    scene = SceneSpec(objects=(
        ObjectSpec(name="shelf", shape=BoxShape(type="box", size=(0.1, 0.1, 0.1)), pose=(0.45, -0.1, 0.025, 1, 0, 0, 0), fixed=True),
        ObjectSpec(name="cube", shape=BoxShape(type="box", size=(0.04, 0.04, 0.04)), pose=(0.45, -0.1, 0.065, 1, 0, 0, 0)),
    ))
    simulator = FAKE_SIMULATOR.create()
    simulator.load(scene)
    assert simulator.object_names == ("cube",)
    q, g = _pick_and_place()
    q[0, :20] = [0.45, -0.1, 0.025]  # the shelf's centre; the cube is 4 cm above it
    result = simulator.rollout(q, g, FPS)
    assert result.object_poses.shape == (1, 60, 1, 7)
    np.testing.assert_allclose(result.object_poses[0, -1, 0, :3], BOWL + [0, 0, 0.09])
