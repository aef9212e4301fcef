"""rigid_flow and video_depth: contracts, the robust fits, a scripted paper-task video with
ground truth (hand occlusion included), and clear errors on bad input."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import pose_to_matrix
from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.synthetic import square_scene
from caster_core.types import CameraIntrinsics, Observation, Video
from caster_core.videofile import read_video
from caster_vision.depth.video_depth import VideoDepthEstimator
from caster_vision.evaluation import ScriptedCase, scripted_case, sized_task, track_errors
from caster_vision.specs import RIGID_FLOW, VIDEO_DEPTH, RigidFlowConfig, VideoDepthConfig
from caster_vision.tracking.model_fit import ColourModel
from caster_vision.tracking.rigid_flow import (
    RigidFlowTracker,
    align_depth,
    appearance_check,
    fill_gaps,
    project,
    ransac_rigid,
    reference_depth,
    refine_rgbd,
    smooth_poses,
)

TASK, SEED, SIZE, FRAMES = "block_in_basket", 0, (640, 480), 121
POSITION_TOLERANCE_M = 0.02
"""Largest median position error (m) of the target on the scripted video (typical profile,
monocular depth, 640x480)."""


@parametrize_with_contracts(RIGID_FLOW)
def test_rigid_flow_contract(contract) -> None:
    contract()


@parametrize_with_contracts(VIDEO_DEPTH)
def test_video_depth_contract(contract) -> None:
    contract()


@pytest.fixture(scope="module")
def case() -> ScriptedCase:
    return scripted_case(TASK, SEED, *SIZE, FRAMES, generator_config={"profile": "typical", "depth": "monocular", "visibility_truth": True})


@pytest.fixture(scope="module")
def target_track(case: ScriptedCase):
    target = case.task.targets[0]
    return target, RigidFlowTracker().track(case.video, case.observation, case.task)[target]


def test_ransac_rigid_recovers_a_known_motion_despite_outliers() -> None:
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.05, 0.05, size=(60, 3)) + [0.5, 0.0, 0.1]
    X = pose_to_matrix([0.1, -0.05, 0.2, np.cos(0.3), 0.0, np.sin(0.3), 0.0])
    Q = P @ X[:3, :3].T + X[:3, 3] + rng.normal(0, 0.001, size=P.shape)
    Q[:15] += rng.uniform(0.1, 0.3, size=(15, 3))  # a quarter are gross outliers (an occluder)
    fitted, inliers, rms = ransac_rigid(P, Q, 64, 0.01, np.random.default_rng(0))
    moved, truth = P @ fitted[:3, :3].T + fitted[:3, 3], P @ X[:3, :3].T + X[:3, 3]
    assert np.linalg.norm(moved - truth, axis=1).max() < 0.003
    assert not inliers[:15].any() and inliers[15:].all()
    assert rms < 0.003


def test_align_depth_recovers_scale_and_shift_over_the_background() -> None:
    rng = np.random.default_rng(1)
    metric = rng.uniform(0.6, 1.5, size=(48, 64)).astype(np.float32)
    relative = ((metric - 0.2) / 1.7).astype(np.float32)  # metric = 1.7 * relative + 0.2
    relative[:10] = 5.0  # a moving object: excluded from the background
    background = np.ones(metric.shape, bool)
    background[:10] = False
    relative[40:, :8] = 0.01  # a few background outliers (reflections)
    a, b = align_depth(relative, metric, background, 20000, 10)
    assert a == pytest.approx(1.7, rel=1e-3) and b == pytest.approx(0.2, abs=1e-3)


def test_smoothing_off_is_the_identity_and_on_keeps_unit_quaternions() -> None:
    rng = np.random.default_rng(2)
    poses = np.concatenate([rng.normal(size=(20, 3)), rng.normal(size=(20, 4))], axis=1)
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    np.testing.assert_array_equal(smooth_poses(poses, 1.0), poses)
    smoothed = smooth_poses(poses, 0.5)
    np.testing.assert_allclose(np.linalg.norm(smoothed[:, 3:], axis=1), 1.0, atol=1e-9)
    assert np.abs(np.diff(smoothed[:, :3], axis=0)).mean() < np.abs(np.diff(poses[:, :3], axis=0)).mean()


def test_tracks_the_target_of_a_scripted_paper_task(case: ScriptedCase, target_track) -> None:
    name, track = target_track
    assert track.num_frames == case.video.num_frames
    position, _ = track_errors(track, case.truth, name)
    assert np.median(position) <= POSITION_TOLERANCE_M, f"median position error {np.median(position):.3f} m"
    # visible where the block is in sight; lost only where the hand covers it (most of the carry)
    covered = np.asarray(case.truth.error_flags[f"occluded:{name}"])
    lost = ~track.visibility
    assert track.visibility[~covered].mean() > 0.9
    assert lost.any() and (lost & covered).sum() >= 0.9 * lost.sum()


def test_keeps_tracking_through_the_hand_occlusion(case: ScriptedCase, target_track) -> None:
    name, track = target_track
    hand = np.asarray(case.truth.hand_visible)
    first = int(np.argmax(hand))
    assert hand.any() and first > 2, "the scripted hand must appear after the first frames"
    before = track.confidence[1:first].mean()
    assert track.confidence[hand].min() < before, "confidence does not dip while the hand occludes the object"
    position, _ = track_errors(track, case.truth, name)
    last = slice(-10, None)
    assert np.median(position[last]) <= 2 * POSITION_TOLERANCE_M, "tracking lost after the occlusion"
    assert track.confidence[last].mean() > 0.2


def test_without_video_depth_falls_back_to_pnp_with_lower_confidence(case: ScriptedCase) -> None:
    video = Video(frames=case.video.frames, fps=case.video.fps)
    target = case.task.targets[0]
    track = RigidFlowTracker().track(video, case.observation, case.task)[target]
    assert track.num_frames == video.num_frames
    assert track.confidence[1:].max() <= RigidFlowConfig().no_depth_confidence
    position, _ = track_errors(track, case.truth, target)
    assert np.median(position[:20]) < 0.03
    with pytest.raises(BadInputError, match="no depth"):
        RigidFlowTracker(RigidFlowConfig(require_depth=True)).track(video, case.observation, case.task)


def test_empty_mask_is_a_clear_error() -> None:
    square = square_scene(seed=1)
    seg = np.array(square.observation.segmentation)
    block = [i for i, n in square.observation.labels.items() if n == square.task.targets[0]][0]
    seg[seg == block] = 0
    observation = dataclasses.replace(square.observation, segmentation=seg)
    with pytest.raises(BadInputError, match="mask of 'block' is empty") as info:
        RigidFlowTracker().track(square.video, observation, square.task)
    assert info.value.hint


def test_missing_calibration_or_segmentation_is_a_clear_error() -> None:
    square = square_scene(seed=1)
    obs = square.observation
    no_pose = dataclasses.replace(obs, X_WC=np.zeros((4, 4)))
    with pytest.raises(BadInputError, match="calibration") as info:
        RigidFlowTracker().track(square.video, no_pose, square.task)
    assert info.value.hint
    no_seg = Observation(rgb=obs.rgb, depth=obs.depth, intrinsics=obs.intrinsics, X_WC=obs.X_WC)
    with pytest.raises(BadInputError, match="segmentation"):
        RigidFlowTracker().track(square.video, no_seg, square.task)
    small = Video(frames=square.video.frames[:, :24, :32], fps=square.video.fps)
    with pytest.raises(BadInputError, match="calibration is 64x48"):
        RigidFlowTracker().track(small, obs, square.task)


def test_video_depth_returns_the_video_depth_and_errors_without() -> None:
    video = square_scene(seed=2, num_frames=6).video
    depth = VideoDepthEstimator().estimate(video)
    assert depth.dtype == np.float32
    np.testing.assert_array_equal(depth, video.depth)
    bare = Video(frames=video.frames, fps=video.fps)
    with pytest.raises(BadInputError, match="no depth") as info:
        VideoDepthEstimator().estimate(bare)
    assert "monocular" in info.value.hint
    assert not VideoDepthEstimator(VideoDepthConfig(on_missing="zeros")).estimate(bare).any()


def test_real_video_files_route(case: ScriptedCase, tmp_path) -> None:
    """The documented route for a recorded video: an mp4, a mask PNG, a calibration JSON and a
    first-frame depth file; no video depth (PnP frames)."""
    writer = cv2.VideoWriter(str(tmp_path / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), case.video.fps, case.video.size)
    for frame in case.video.frames:
        writer.write(frame[..., ::-1])
    writer.release()
    obs, target = case.observation, case.task.targets[0]
    ident = [i for i, n in obs.labels.items() if n == target][0]
    cv2.imwrite(str(tmp_path / "mask.png"), ((obs.segmentation == ident) * 255).astype(np.uint8))
    k = obs.intrinsics
    (tmp_path / "calibration.json").write_text(json.dumps(
        {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height, "X_WC": obs.X_WC.tolist()}))
    np.save(tmp_path / "depth0.npy", np.asarray(obs.depth))

    frames, fps = read_video(tmp_path / "video.mp4")
    calib = json.loads((tmp_path / "calibration.json").read_text())
    intrinsics = CameraIntrinsics(calib["fx"], calib["fy"], calib["cx"], calib["cy"], calib["width"], calib["height"])
    mask = cv2.imread(str(tmp_path / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    observation = Observation(rgb=frames[0], depth=np.load(tmp_path / "depth0.npy"), intrinsics=intrinsics,
                              X_WC=np.asarray(calib["X_WC"], float), segmentation=mask.astype(np.int32), labels={1: target})
    track = RigidFlowTracker().track(Video(frames=frames, fps=fps), observation, case.task)[target]
    position, _ = track_errors(track, case.truth, target)
    assert track.num_frames == case.video.num_frames
    assert np.median(position) < 0.05, f"median position error {np.median(position):.3f} m"


def test_few_points_update_translation_only() -> None:
    """Below min_rotation_points inliers the fit keeps the last rotation (a tight rotation
    prior) and refits the translation to the points' pixels and depths."""
    square = square_scene(seed=1)
    obs = square.observation
    X = pose_to_matrix([0.0, 0.0, 0.0, np.cos(0.1), 0.0, 0.0, np.sin(0.1)])
    P0 = np.array([[0.45, -0.1, 0.03], [0.46, -0.09, 0.03], [0.44, -0.11, 0.03]])
    shift = np.array([0.02, -0.01, 0.0])
    Q = P0 @ X[:3, :3].T + shift
    uv, z = project(Q, obs.intrinsics, obs.X_WC)
    start = X.copy()
    start[:3, :3] = np.eye(3)  # a wrong rotation from a 3-point fit ...
    start[:3, 3] = 0.0
    held = refine_rgbd(start, P0, uv, z, np.full(3, 0.005), obs.intrinsics, obs.X_WC, 0.5, X[:3, :3], 1e-4)
    np.testing.assert_allclose(held[:3, :3], X[:3, :3], atol=1e-3)  # ... is replaced by the held one
    np.testing.assert_allclose(held[:3, 3], shift, atol=0.002)


def _camera() -> tuple[CameraIntrinsics, np.ndarray]:
    K = CameraIntrinsics(580.0, 580.0, 320.0, 240.0, 640, 480)
    X_WC = np.eye(4)
    X_WC[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]  # looking along +x of W
    X_WC[:3, 3] = [-0.8, 0.0, 0.1]
    return K, X_WC


def test_refine_rgbd_beats_kabsch_on_noisy_depth() -> None:
    """Sharp pixels fix the rotation that 2 % depth noise leaves loose in a 3-D fit."""
    K, X_WC = _camera()
    rng = np.random.default_rng(4)
    P = rng.uniform(-0.04, 0.04, size=(40, 3))
    q = np.array([np.cos(0.2), 0.1, np.sin(0.2), 0.0])
    X = pose_to_matrix([0.01, 0.02, -0.01, *(q / np.linalg.norm(q))])
    moved = P @ X[:3, :3].T + X[:3, 3]
    uv, z = project(moved, K, X_WC)
    uv = uv + rng.normal(0.0, 0.3, uv.shape)
    z_noisy = z * (1.0 + rng.normal(0.0, 0.01, z.shape))
    from caster_vision.tracking.rigid_flow import back_project, kabsch

    R_k, t_k = kabsch(P, back_project(uv, z_noisy, K, X_WC))
    X_k = np.eye(4)
    X_k[:3, :3], X_k[:3, 3] = R_k, t_k
    refined = refine_rgbd(X_k, P, uv, z_noisy, 0.01 * z, K, X_WC, 0.3)

    def angle(A: np.ndarray) -> float:
        return float(np.degrees(np.arccos(np.clip((np.trace(A[:3, :3].T @ X[:3, :3]) - 1) / 2, -1, 1))))

    assert angle(refined) < 0.5 * angle(X_k) and angle(refined) < 1.0
    assert np.linalg.norm(refined[:3, 3] - X[:3, 3]) < 0.003


def test_fill_gaps_interpolates_between_tracked_frames_and_holds_at_the_end() -> None:
    motions = [np.eye(4) for _ in range(7)]
    for t, x in ((0, 0.0), (1, 0.0), (5, 0.4)):
        motions[t][0, 3] = x
    visible = np.array([True, True, False, False, False, True, False])
    motions[6] = motions[5].copy()
    filled = fill_gaps(motions, visible)
    np.testing.assert_allclose([m[0, 3] for m in filled], [0.0, 0.0, 0.1, 0.2, 0.3, 0.4, 0.4])


def test_reference_depth_takes_the_observed_depth_where_it_agrees() -> None:
    rng = np.random.default_rng(5)
    observed = np.full((40, 50), 0.8, np.float32)
    video = (observed * (1.0 + rng.normal(0.0, 0.02, observed.shape))).astype(np.float32)
    video[10:20, 10:20] = 0.6  # the video's first frame shows something else there
    out = reference_depth(observed, video, 0.05)
    np.testing.assert_array_equal(out[25:], observed[25:])
    np.testing.assert_array_equal(out[12:18, 12:18], video[12:18, 12:18])
    np.testing.assert_array_equal(reference_depth(observed, None, 0.05), observed)


def test_a_hinged_target_starts_at_its_initial_angle() -> None:
    """close_lid: the lid starts open (its hinge's initial angle), not at the pose written in
    the scene (angle 0)."""
    small = scripted_case("close_lid", 1, 320, 240, 12, generator_config={"profile": "typical", "depth": "monocular"})
    track = RigidFlowTracker().track(small.video, small.observation, small.task)["lid"]
    position, rotation = track_errors(track, small.truth, "lid")
    assert position[0] < 0.005 and np.degrees(rotation[0]) < 2.0
    assert np.median(position) < 0.02


def test_a_lost_object_is_found_again(case: ScriptedCase) -> None:
    """The object jumps 40 px to the right during two blank frames: flow loses it and the
    propagated mask misses it; the re-detection (ORB, or its colour) finds it at the new
    place; without either it is held where it was."""
    frames0, depth0 = case.video.frames[0], case.video.depth[0]
    blank = np.zeros_like(frames0)
    frames = np.stack([frames0] * 8 + [blank] * 2 + [np.roll(frames0, 40, axis=1)] * 8)
    depth = np.stack([depth0] * 10 + [np.roll(depth0, 40, axis=1)] * 8)
    video = Video(frames=frames, fps=case.video.fps, depth=depth)
    target = case.task.targets[0]
    obs = case.observation

    def shift(config: RigidFlowConfig) -> tuple[np.ndarray, np.ndarray]:
        track = RigidFlowTracker(config).track(video, obs, case.task)[target]
        uv, _ = project(track.poses_W[[0, -1], :3], obs.intrinsics, obs.X_WC)
        return uv[1] - uv[0], track.visibility

    moved, visible = shift(RigidFlowConfig())
    assert not visible[8:10].any() and visible[-4:].all()
    assert abs(moved[0] - 40.0) < 3.0 and abs(moved[1]) < 3.0, moved
    by_colour, _ = shift(RigidFlowConfig(relocalize=False))  # colour alone finds it too (rotation held)
    assert abs(by_colour[0] - 40.0) < 5.0 and abs(by_colour[1]) < 5.0, by_colour
    held, _ = shift(RigidFlowConfig(relocalize=False, colour_redetect=False))
    assert np.linalg.norm(held) < 5.0, held


@pytest.fixture(scope="module")
def banana_in_pan_picture():
    registry = Registry.discover()
    task = registry.create("task_suite", "paper").load("banana_in_pan")
    simulator = registry.create("simulator", "mujoco")
    simulator.load(task.scene)
    return registry, task, simulator.render("front")


@pytest.fixture(scope="module")
def small_banana_in_pan_picture(banana_in_pan_picture):
    """The same at 320 x 240 (pinhole scaled): a quarter of the pixels to render and track."""
    registry, task, _ = banana_in_pan_picture
    task = sized_task(task, 320, 240)
    simulator = registry.create("simulator", "mujoco")
    simulator.load(task.scene)
    return registry, task, simulator.render(task.scene.cameras[0].name)


@pytest.mark.parametrize("label", ["vanish", "morph"])
def test_frames_where_the_object_is_gone_or_changed_are_lost(small_banana_in_pan_picture, label) -> None:
    registry, task, observation = small_banana_in_pan_picture
    generator = registry.create("video_generator", "scripted", {
        "profile": "typical", "depth": "monocular", "visibility_truth": True, f"{label}_rate": 1.0})
    video, truth = generator.generate_with_truth(task, observation, 0, 121, 24.0)
    track = RigidFlowTracker().track(video, observation, task)["banana"]
    gone = np.asarray(truth.error_flags[label])
    lost = ~track.visibility
    out_of_sight = gone | np.asarray(truth.error_flags["occluded:banana"])
    assert (lost & gone).sum() >= 0.9 * gone.sum()
    assert (lost & out_of_sight).sum() >= 0.9 * lost.sum()
    assert np.all(track.confidence[lost] == 0.0)
    without = RigidFlowTracker(RigidFlowConfig(appearance_check=False)).track(video, observation, task)["banana"]
    assert (~without.visibility & gone).sum() < 0.5 * gone.sum()  # flow alone holds on to the place


def test_a_pose_below_the_table_lowers_the_confidence(banana_in_pan_picture) -> None:
    _, task, observation = banana_in_pan_picture
    mask = observation.segmentation == {v: k for k, v in observation.labels.items()}["banana"]
    frames = np.repeat(observation.rgb[None], 3, axis=0)
    video = Video(frames=frames, fps=24.0, depth=np.repeat(observation.depth[None], 3, axis=0))
    sunk = [np.eye(4), np.eye(4), np.eye(4)]
    sunk[1][2, 3] = -0.03  # the banana's seen top 1.5 cm into the table
    sunk[2][2, 3] = -0.07  # all of it
    colour = ColourModel.fit(observation.rgb, mask)
    visible, confidence = appearance_check(video, None, observation, mask, colour, sunk, np.ones(3, bool), np.ones(3),
                                           task.scene.table.height, RigidFlowConfig())
    assert visible.all() and 0.5 < confidence[1] < 1.0 and confidence[2] < 0.3
