"""Checks for Simulators, on the tiny scene (:func:`caster_core.testing.fixtures.tiny_scene`).

Joint targets are smooth random curves of 0.3 (joint units) amplitude around 0, with a gripper
that closes part-way; the checks never assume what the joints mean, except the one for
capability ``robot``: a simulator that declares it drives the arm joints of the scene robot's
description (rad, in its order) and reports the description's TCP frame as ``ee_poses``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from caster_core.geometry import compose_poses, is_valid_pose, quat_angle, quat_from_rotvec
from caster_core.plugin import Kind
from caster_core.rollouts import join_pieces
from caster_core.specs import SceneSpec
from caster_core.testing.contracts.base import (
    CheckContext,
    contract,
    expect_clear_error,
    require,
)
from caster_core.testing.fixtures import tiny_scene
from caster_core.types import Observation, RolloutBatch

FPS = 24.0
NUM_FRAMES = 16
FIELDS = ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin", "unstable")


def _loaded(ctx: CheckContext, scene: SceneSpec | None = None) -> Any:
    simulator = ctx.build()
    simulator.load(scene if scene is not None else tiny_scene())
    return simulator


def _moved_scene() -> SceneSpec:
    """The tiny scene with every object 3 cm further along y."""
    scene = tiny_scene()
    objects = tuple(o.model_copy(update={"pose": (o.pose[0], o.pose[1] + 0.03, *o.pose[2:])}) for o in scene.objects)
    return scene.model_copy(update={"objects": objects})


def _targets(num_joints: int, batch: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets ``(B, T, J)`` and gripper targets ``(B, T)`` (open, then closed)."""
    rng = np.random.default_rng(seed)
    t = np.arange(NUM_FRAMES) / FPS
    frequency = rng.uniform(0.5, 2.0, size=(batch, 1, num_joints))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(batch, 1, num_joints))
    joints = 0.3 * np.sin(2.0 * np.pi * frequency * t[None, :, None] + phase)
    switch = rng.integers(NUM_FRAMES // 4, 3 * NUM_FRAMES // 4, size=batch)
    gripper = (np.arange(NUM_FRAMES)[None, :] >= switch[:, None]).astype(float)
    return joints, gripper


def _difference(a: RolloutBatch, b: RolloutBatch, atol: float = 0.0, rows: slice | None = None) -> str | None:
    """The first field in which ``a`` and ``b`` (rows ``rows`` of ``a``) differ, or None."""
    if tuple(a.object_names) != tuple(b.object_names):
        return f"object_names {a.object_names} vs {b.object_names}"
    for name in FIELDS:
        x = np.asarray(getattr(a, name))
        x = x[rows] if rows is not None else x
        y = np.asarray(getattr(b, name))
        if x.shape != y.shape:
            return f"{name} shapes {x.shape} vs {y.shape}"
        same = np.array_equal(x, y, equal_nan=True) if atol == 0 else np.allclose(x, y, rtol=0, atol=atol, equal_nan=True)
        if not same:
            return f"{name} (largest difference {float(np.nanmax(np.abs(x.astype(float) - y.astype(float)))):.3g})"
    return None


@contract(Kind.SIMULATOR)
def loads_scene(ctx: CheckContext) -> None:
    """After load, object_names are the scene's movable objects and num_joints is >= 1."""
    simulator = _loaded(ctx)
    scene = tiny_scene()
    names = tuple(simulator.object_names)
    movable = {o.name for o in scene.objects if not o.fixed}
    require(len(set(names)) == len(names), f"object_names repeat a name: {names}")
    require(set(names) <= set(scene.object_names()), f"object_names {names} include names not in the scene")
    require(movable <= set(names), f"object_names {names} miss movable objects {sorted(movable - set(names))}")
    require(isinstance(simulator.num_joints, int) and simulator.num_joints >= 1, f"num_joints is {simulator.num_joints!r}")


@contract(Kind.SIMULATOR)
def rollout_shapes(ctx: CheckContext) -> None:
    """rollout of (B, T, J) targets is a RolloutBatch (B, T, ...) of valid, finite values."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints)
    result = simulator.rollout(joints, gripper, FPS)
    require(isinstance(result, RolloutBatch), f"rollout returned a {type(result).__name__}, not a RolloutBatch")
    B, T, M = joints.shape[0], NUM_FRAMES, len(simulator.object_names)
    require(
        tuple(result.object_names) == tuple(simulator.object_names),
        f"rollout reports {result.object_names}, the simulator {simulator.object_names}",
    )
    require(result.object_poses.shape == (B, T, M, 7), f"object_poses are {result.object_poses.shape}, expected {(B, T, M, 7)}")
    require(result.joint_positions.shape[:2] == (B, T), f"joint_positions are {result.joint_positions.shape}")
    require(not result.unstable.any(), f"smooth small targets were flagged unstable: {result.unstable}")
    require(is_valid_pose(result.object_poses), "object_poses are not finite poses with unit quaternions")
    require(is_valid_pose(result.ee_poses), "ee_poses are not finite poses with unit quaternions")
    require(bool(np.all(np.isfinite(result.joint_positions))), "joint_positions are not finite")
    force = result.peak_contact_force_n
    require(bool(np.all(np.isfinite(force) & (force >= 0))), f"peak contact forces must be finite and >= 0: {force}")
    require(bool(np.all(np.isfinite(result.joint_limit_margin))), "joint_limit_margin is not finite")


@contract(Kind.SIMULATOR)
def rollout_leaves_state_unchanged(ctx: CheckContext) -> None:
    """A second rollout of the same targets is identical to the first."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints)
    first = simulator.rollout(joints, gripper, FPS)
    second = simulator.rollout(joints, gripper, FPS)
    difference = _difference(first, second)
    require(difference is None, f"the second rollout differs from the first in {difference}: rollout changed the state")


@contract(Kind.SIMULATOR)
def snapshot_restore_reproduces_rollout(ctx: CheckContext) -> None:
    """restore(snapshot) after loading another scene reproduces a rollout exactly, in the same
    instance and in a fresh one."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints)
    state = simulator.snapshot()
    require(isinstance(state, bytes), f"snapshot returned a {type(state).__name__}, not bytes")
    expected = simulator.rollout(joints, gripper, FPS)
    simulator.load(_moved_scene())
    moved = simulator.rollout(joints, gripper, FPS)
    require(_difference(expected, moved) is not None, "loading a scene with moved objects did not change the rollout")
    simulator.restore(state)
    difference = _difference(expected, simulator.rollout(joints, gripper, FPS))
    require(difference is None, f"after restore the rollout differs in {difference}")
    fresh = _loaded(ctx, _moved_scene())
    fresh.restore(state)
    difference = _difference(expected, fresh.rollout(joints, gripper, FPS))
    require(difference is None, f"restored into a fresh instance, the rollout differs in {difference}")


@contract(Kind.SIMULATOR)
def batched_equals_sequential(ctx: CheckContext) -> None:
    """Row b of a batched rollout equals rolling out row b alone from the same state."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints, batch=4, seed=1)
    state = simulator.snapshot()
    batch = simulator.rollout(joints, gripper, FPS)
    for b in range(joints.shape[0]):
        simulator.restore(state)
        alone = simulator.rollout(joints[b:b + 1], gripper[b:b + 1], FPS)
        difference = _difference(batch, alone, atol=1e-9, rows=slice(b, b + 1))
        require(difference is None, f"row {b} of the batch differs from rolling it out alone in {difference}")


@contract(Kind.SIMULATOR)
def deterministic(ctx: CheckContext) -> None:
    """Two fresh instances of the same scene give identical rollouts."""
    a, b = _loaded(ctx), _loaded(ctx)
    joints, gripper = _targets(a.num_joints, seed=2)
    difference = _difference(a.rollout(joints, gripper, FPS), b.rollout(joints, gripper, FPS))
    require(difference is None, f"two instances differ in {difference}")


@contract(Kind.SIMULATOR)
def unstable_flagged_not_raised(ctx: CheckContext) -> None:
    """NaN joint targets or an infinite gripper target flag their row unstable (no exception);
    the finite row is unaffected and valid."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints, batch=3, seed=3)
    joints[1, NUM_FRAMES // 2] = np.nan
    gripper[2, NUM_FRAMES // 3] = np.inf
    result = simulator.rollout(joints, gripper, FPS)
    flags = np.asarray(result.unstable)
    require(flags.tolist() == [False, True, True], f"unstable is {flags.tolist()}, expected [False, True, True]")
    require(is_valid_pose(result.object_poses[0]) and is_valid_pose(result.ee_poses[0]), "the finite row's poses are not valid")
    require(bool(np.all(np.isfinite(result.joint_positions[0]))), "the finite row's joint positions are not finite")


@contract(Kind.SIMULATOR)
def bad_targets_are_a_clear_error(ctx: CheckContext) -> None:
    """Joint targets with the wrong joint count, or gripper targets of the wrong shape, raise an
    error (a caster error or ValueError)."""
    simulator = _loaded(ctx)
    joints, gripper = _targets(simulator.num_joints)
    wrong = np.zeros(joints.shape[:2] + (simulator.num_joints + 1,))
    expect_clear_error(lambda: simulator.rollout(wrong, gripper, FPS), f"joint targets with {simulator.num_joints + 1} joints")
    expect_clear_error(lambda: simulator.rollout(joints, gripper[:, :-1], FPS), "gripper targets one frame short")


@contract(Kind.SIMULATOR, requires={"render"})
def render_shapes(ctx: CheckContext) -> None:
    """render of a scene camera gives an Observation of the camera's size with segmentation
    labelled by scene objects; an unknown camera is a clear error."""
    simulator = _loaded(ctx)
    scene = tiny_scene()
    camera = scene.cameras[0]
    observation = simulator.render(camera.name)
    require(isinstance(observation, Observation), f"render returned a {type(observation).__name__}, not an Observation")
    require(
        observation.rgb.shape == (camera.height, camera.width, 3),
        f"rgb is {observation.rgb.shape}, the camera is {camera.width}x{camera.height}",
    )
    require(bool(np.all(np.isfinite(observation.depth) & (observation.depth >= 0))), "depth must be finite and >= 0")
    require(observation.segmentation is not None, "render gave no segmentation")
    unknown = sorted(set(observation.labels.values()) - set(scene.object_names()))
    require(not unknown, f"segmentation labels {unknown} are not scene objects")
    expect_clear_error(lambda: simulator.render("no_such_camera"), "render('no_such_camera')")


@contract(Kind.SIMULATOR, requires={"pose_render"})
def pose_render_places_objects(ctx: CheckContext) -> None:
    """render_poses(camera, object_poses (T, M, 7), robot_q) gives RGB (T, H, W, 3) uint8, depth
    (T, H, W) float32 m and segmentation (T, H, W) int32; frame 0 at the scene's poses matches
    render(camera); an object lifted 10 cm shows up higher in the image;
    malformed poses are a clear error."""
    from caster_core.geometry import matrix_to_pose
    from caster_core.scene import initial_poses

    simulator = _loaded(ctx)
    scene = tiny_scene()
    camera = scene.cameras[0]
    names = tuple(simulator.object_names)
    start = initial_poses(scene)
    poses0 = np.stack([matrix_to_pose(start[name]) for name in names])
    poses = np.repeat(poses0[None], 2, axis=0)
    block = names.index("block")
    poses[1, block, 2] += 0.10
    result = simulator.render_poses(camera.name, poses, None)
    require(isinstance(result, tuple) and len(result) == 3, "render_poses must return (rgb, depth, segmentation)")
    rgb, depth, segmentation = (np.asarray(a) for a in result)
    H, W = camera.height, camera.width
    require(rgb.shape == (2, H, W, 3) and rgb.dtype == np.uint8, f"rgb is {rgb.shape} {rgb.dtype}, expected (2, {H}, {W}, 3) uint8")
    require(depth.shape == (2, H, W) and depth.dtype == np.float32, f"depth is {depth.shape} {depth.dtype}, expected (2, {H}, {W}) float32")
    require(
        segmentation.shape == (2, H, W) and segmentation.dtype == np.int32,
        f"segmentation is {segmentation.shape} {segmentation.dtype}, expected (2, {H}, {W}) int32",
    )
    require(bool(np.all(np.isfinite(depth) & (depth >= 0))), "depth must be finite and >= 0")
    still = simulator.render(camera.name)
    differ = np.mean(np.abs(rgb[0].astype(int) - still.rgb.astype(int)) > 8)
    require(differ < 0.01, f"frame 0 at the scene's own poses differs from render() in {differ:.1%} of the pixels")
    label = next(k for k, v in still.labels.items() if v == "block")
    rows = [np.flatnonzero((segmentation[t] == label).any(axis=1)) for t in range(2)]
    require(all(r.size > 0 for r in rows), "the block is not visible in the segmentation of both frames")
    require(rows[1].mean() < rows[0].mean() - 1, "lifting the block 10 cm did not move it up in the image")
    expect_clear_error(lambda: simulator.render_poses(camera.name, poses[:, :-1], None), "object_poses with one object missing")
    expect_clear_error(lambda: simulator.render_poses("no_such_camera", poses, None), "render_poses('no_such_camera')")


TCP_CONFIGURATIONS = 100
TCP_TOLERANCE_M = 1e-3
TCP_TOLERANCE_RAD = 1e-3


def _tilted_base_scene() -> SceneSpec:
    """The tiny scene with the robot base moved and turned, so that ``X_WB`` matters."""
    scene = tiny_scene()
    q_z = quat_from_rotvec([0.0, 0.0, 0.5])
    base = (0.05, -0.03, 0.02, *(float(v) for v in q_z))
    return scene.model_copy(update={"robot": scene.robot.model_copy(update={"base_pose": base})})


@contract(Kind.SIMULATOR, requires={"robot"})
def ee_poses_match_kinematics(ctx: CheckContext) -> None:
    """ee_poses are Pinocchio's TCP pose (caster_core.kinematics) of the reported joint
    positions mapped through the scene's X_WB, within 1 mm and 1 mrad, over a rollout holding
    100 random in-limit configurations (every reported frame is compared)."""
    from caster_core.kinematics import RobotKinematics
    from caster_core.robots import robot_description

    scene = _tilted_base_scene()
    simulator = _loaded(ctx, scene)
    kinematics = RobotKinematics.load(robot_description(scene.robot.name))
    require(
        simulator.num_joints == kinematics.num_joints,
        f"num_joints is {simulator.num_joints}, robot '{scene.robot.name}' has {kinematics.num_joints} arm joints",
    )
    span = kinematics.upper - kinematics.lower
    rng = np.random.default_rng(7)
    q = kinematics.lower + 0.05 * span + 0.9 * span * rng.random((TCP_CONFIGURATIONS, kinematics.num_joints))
    frames = 4
    result = simulator.rollout(np.repeat(q[:, None], frames, axis=1), np.zeros((TCP_CONFIGURATIONS, frames)), FPS)
    require(not result.unstable.any(), f"holding in-limit configurations was flagged unstable in rows {np.flatnonzero(result.unstable)}")
    X_WT = compose_poses(np.asarray(scene.robot.base_pose, float), kinematics.tcp_pose(result.joint_positions))
    position = np.linalg.norm(X_WT[..., :3] - result.ee_poses[..., :3], axis=-1)
    rotation = quat_angle(X_WT[..., 3:], result.ee_poses[..., 3:])
    worst = np.unravel_index(int(np.argmax(position)), position.shape)
    require(
        position.max() <= TCP_TOLERANCE_M,
        f"ee_poses are up to {position.max() * 1e3:.2f} mm from the kinematics' TCP of joint_positions "
        f"(row {worst[0]}, frame {worst[1]}); is ee_poses the TCP frame in W?",
    )
    require(
        rotation.max() <= TCP_TOLERANCE_RAD,
        f"ee_poses are turned up to {rotation.max():.4f} rad from the kinematics' TCP of joint_positions",
    )


@contract(Kind.SIMULATOR, requires={"record"})
def record_matches_rollout(ctx: CheckContext) -> None:
    """record logs the rollout's own motion (the same poses as rollout), finite torques and
    gripper widths for every frame, and every stride-th frame of each camera with depth and
    a segmentation whose labels name the scene's objects."""
    from caster_core.demos import Recording

    simulator = _loaded(ctx)
    q, g = _targets(simulator.num_joints, batch=1, seed=5)
    camera = tiny_scene().cameras[0].name
    recording = simulator.record(q[0], g[0], FPS, [camera], 3)
    require(isinstance(recording, Recording), f"record returned a {type(recording).__name__}, not a Recording")
    plain = simulator.rollout(q, g, FPS)
    difference = _difference(recording.rollout, plain, atol=1e-9)
    require(difference is None, f"the recorded rollout differs from rollout: {difference}")
    require(np.isfinite(recording.joint_torques).all() and np.isfinite(recording.gripper_width).all(), "torques or widths are not finite")
    require(bool(np.all(recording.gripper_width >= -1e-6)), "a gripper width is negative")
    stream = recording.cameras[0]
    require(stream.name == camera and list(stream.frame_indices) == list(range(0, NUM_FRAMES, 3)),
            f"camera '{stream.name}' recorded frames {list(stream.frame_indices)}, expected every 3rd of {NUM_FRAMES}")
    require(set(recording.labels_order) == set(tiny_scene().object_names()),
            f"labels_order {recording.labels_order} does not name the scene's objects {tiny_scene().object_names()}")
    seen = np.unique(recording.segmentation[camera])
    require(seen.max() <= len(recording.labels_order) and seen.max() > 0, f"segmentation ids {seen.tolist()} do not index labels_order")


PIECE_TOLERANCE = 1e-6
"""How far (m, quaternion units, rad) the poses and joints of advancing in pieces may lie from one
rollout of the whole."""

PIECE_FORCE_TOLERANCE_N = 1.0
PIECE_MARGIN_TOLERANCE_RAD = 1e-3
"""How far the pieces' contact-force peak (N) and joint-limit margin (rad), aggregated, may lie
from the whole rollout's: each piece also counts the physics step after its last frame, under
that frame's targets, where the whole rollout runs the next frame's."""


@contract(Kind.SIMULATOR, requires={"closed_loop"})
def advance_in_pieces_equals_one_rollout(ctx: CheckContext) -> None:
    """advance keeps the end state: advancing a fresh twin by 5 frames, then 11, gives the
    frames of one rollout of all 16 in another fresh twin (poses and joints within 1e-6, the
    joined peaks and margins within 1 N and 1e-3 rad), and the first piece alone is the
    rollout of its targets."""
    whole_twin, twin = _loaded(ctx), _loaded(ctx)
    q, g = _targets(twin.num_joints, batch=1, seed=6)
    whole = whole_twin.rollout(q, g, FPS)
    cut = 5
    first = twin.advance(q[0, :cut], g[0, :cut], FPS)
    require(isinstance(first, RolloutBatch), f"advance returned a {type(first).__name__}, not a RolloutBatch")
    require(first.object_poses.shape[:2] == (1, cut), f"advance of {cut} frames gave object_poses {first.object_poses.shape}")
    alone = _loaded(ctx).rollout(q[:, :cut], g[:, :cut], FPS)
    difference = _difference(first, alone, atol=PIECE_TOLERANCE)
    require(difference is None, f"advance of {cut} frames differs from the rollout of the same targets in {difference}")
    second = twin.advance(q[0, cut:], g[0, cut:], FPS)
    joined = join_pieces([first, second])
    for name in ("object_poses", "ee_poses", "joint_positions", "unstable"):
        a, b = np.asarray(getattr(joined, name), float), np.asarray(getattr(whole, name), float)
        require(a.shape == b.shape, f"the pieces' {name} are {a.shape}, the whole rollout's {b.shape}")
        worst = float(np.max(np.abs(a - b)))
        require(worst <= PIECE_TOLERANCE,
                f"advancing by {cut} then {NUM_FRAMES - cut} frames differs from one rollout of {NUM_FRAMES} in {name} "
                f"(largest difference {worst:.3g}): does advance keep the state it ends in?")
    force = float(np.max(np.abs(joined.peak_contact_force_n - whole.peak_contact_force_n)))
    require(force <= PIECE_FORCE_TOLERANCE_N, f"the pieces' contact-force peaks differ from the whole rollout's by {force:.3g} N")
    margin = float(np.max(np.abs(joined.joint_limit_margin - whole.joint_limit_margin)))
    require(margin <= PIECE_MARGIN_TOLERANCE_RAD, f"the pieces' joint-limit margins differ from the whole rollout's by {margin:.3g}")


@contract(Kind.SIMULATOR, requires={"closed_loop"})
def unstable_advance_leaves_state(ctx: CheckContext) -> None:
    """advance of NaN joint targets or an infinite gripper target is flagged unstable (no
    exception) and leaves the state as it was: the next advance equals a fresh twin's; targets
    of the wrong shape are a clear error."""
    twin = _loaded(ctx)
    q, g = _targets(twin.num_joints, batch=1, seed=8)
    bad_q = q[0].copy()
    bad_q[NUM_FRAMES // 2] = np.nan
    bad_g = g[0].copy()
    bad_g[NUM_FRAMES // 3] = np.inf
    for joints, grip, what in ((bad_q, g[0], "NaN joint targets"), (q[0], bad_g, "an infinite gripper target")):
        result = twin.advance(joints, grip, FPS)
        require(np.asarray(result.unstable).tolist() == [True], f"advance of {what}: unstable is {np.asarray(result.unstable).tolist()}")
    difference = _difference(twin.advance(q[0], g[0], FPS), _loaded(ctx).advance(q[0], g[0], FPS))
    require(difference is None, f"after unstable advances the next advance differs from a fresh twin's in {difference}")
    expect_clear_error(lambda: twin.advance(q[0, :, :-1], g[0], FPS), "advance of joint targets one joint short")
    expect_clear_error(lambda: twin.advance(q[0], g[0, :-1], FPS), "advance of gripper targets one frame short")
