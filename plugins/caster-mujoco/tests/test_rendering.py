"""Offscreen RGB, metric depth, per-object segmentation and rollout videos."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.specs import CameraSpec
from caster_core.testing.fixtures import tiny_scene
from caster_core.testing.synthetic import back_project
from caster_core.videofile import read_video

FPS = 24.0


def scene_with_cameras():
    cameras = (
        CameraSpec(name="front", width=160, height=120, position=(1.2, 0.1, 0.6), look_at=(0.5, 0.0, 0.0)),
        CameraSpec(name="top", width=96, height=64, position=(0.5, 0.0, 1.2), look_at=(0.5, 0.0, 0.0)),
    )
    return tiny_scene().model_copy(update={"cameras": cameras})


def test_depth_and_segmentation_are_metric_and_per_object(make_simulator) -> None:
    scene = scene_with_cameras()
    observation = make_simulator(scene).render("front")
    assert observation.rgb.shape == (120, 160, 3) and observation.rgb.dtype == np.uint8
    assert observation.depth.dtype == np.float32 and observation.segmentation.dtype == np.int32
    assert dict(observation.labels) == {1: "block", 2: "bowl", 3: "mug"}
    for label, obj in enumerate(scene.objects, start=1):
        ys, xs = np.nonzero(observation.segmentation == label)
        assert len(xs) > 4, f"{obj.name} is not visible"
        uv = np.stack([xs, ys], axis=1) + 0.5  # pixel centres
        points = back_project(uv, observation.depth[ys, xs], observation.intrinsics, observation.X_WC)
        # Every back-projected pixel of the object lies on its surface: within its bounding box.
        extent = np.array(obj.shape.size) / 2 if obj.shape.type == "box" else np.array(
            [obj.shape.radius, obj.shape.radius, obj.shape.height / 2])
        inside = np.abs(points - np.array(obj.pose[:3])) <= extent + 1e-3
        assert inside.all(), f"{obj.name}: {np.abs(points - np.array(obj.pose[:3])).max(axis=0)} vs {extent}"
    # The robot, table and floor are background in the segmentation and have depth.
    assert (observation.segmentation == 0).any() and (observation.depth > 0).all()


def test_top_camera_sees_the_table_at_its_distance(make_simulator) -> None:
    observation = make_simulator(scene_with_cameras()).render("top")
    table = observation.segmentation == 0
    # Straight down from 1.2 m: the bare table top is 1.2 m away along the optical axis.
    np.testing.assert_allclose(np.median(observation.depth[table]), 1.2, atol=1e-4)
    np.testing.assert_allclose(observation.X_WC[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)


def test_unknown_camera_names_the_cameras(make_simulator) -> None:
    simulator = make_simulator(scene_with_cameras())
    with pytest.raises(BadInputError) as error:
        simulator.render("side")
    assert "front" in error.value.hint and "top" in error.value.hint


def test_rollout_video(make_simulator, tmp_path) -> None:
    simulator = make_simulator(scene_with_cameras())
    T = 12
    q = np.tile(simulator.built.robot.home, (T, 1))
    q[:, 0] += np.linspace(0.0, 0.8, T)  # swing the arm about its base
    path = tmp_path / "rollout.mp4"
    frames = simulator.save_rollout_video(path, q, np.zeros(T), FPS, "front")
    assert frames.shape == (T, 120, 160, 3)
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 50, "the arm should move in the video"
    read, fps = read_video(path)
    assert read.shape == frames.shape and fps == pytest.approx(FPS)
    # The simulator's own state did not move: a render still shows the scene as loaded.
    np.testing.assert_array_equal(simulator.render("front").rgb, make_simulator(scene_with_cameras()).render("front").rgb)


def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    environment = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"} | env
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=environment)


def test_mujoco_gl_defaults_to_egl_on_linux() -> None:
    run = _python("import os, caster_mujoco; print(os.environ.get('MUJOCO_GL'))")
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == ("egl" if sys.platform.startswith("linux") else "None")
    kept = _python("import os, caster_mujoco; print(os.environ.get('MUJOCO_GL'))", MUJOCO_GL="osmesa")
    assert kept.stdout.strip() == "osmesa"
    if sys.platform.startswith("linux"):  # blank means GLFW to MuJoCo, so it is treated as unset
        blank = _python("import os, caster_mujoco; print(os.environ.get('MUJOCO_GL'))", MUJOCO_GL=" ")
        assert blank.stdout.strip() == "egl"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is for Linux")
def test_glfw_without_a_display_is_a_clear_error_not_an_abort() -> None:
    code = (
        "from caster_core.errors import PluginLoadError\n"
        "from caster_core.testing.fixtures import tiny_scene\n"
        "from caster_mujoco.specs import MUJOCO\n"
        "sim = MUJOCO.create({}); sim.load(tiny_scene())\n"
        "for _ in range(2):\n"  # GLFW's second failed context used to abort the process
        "    try:\n"
        "        sim.render('front')\n"
        "    except PluginLoadError as exc:\n"
        "        print(exc, '|', exc.hint)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env=environment | {"MUJOCO_GL": "glfw"})
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 2 and all("no display" in line and "MUJOCO_GL=egl" in line for line in lines)


def test_no_gl_backend_is_a_clear_error() -> None:
    code = (
        "from caster_core.errors import PluginLoadError\n"
        "from caster_core.testing.fixtures import tiny_scene\n"
        "from caster_mujoco.specs import MUJOCO\n"
        "sim = MUJOCO.create({}); sim.load(tiny_scene())\n"
        "try:\n"
        "    sim.render('front')\n"
        "except PluginLoadError as exc:\n"
        "    print(exc.hint)\n"
    )
    run = _python(code, MUJOCO_GL="disable")
    assert run.returncode == 0, run.stderr
    assert "libegl1" in run.stdout and "MUJOCO_GL=osmesa" in run.stdout


def _scene_poses(simulator, scene, angles=None):
    from caster_core.geometry import matrix_to_pose
    from caster_core.scene import initial_poses

    start = initial_poses(scene, angles)
    return np.stack([matrix_to_pose(start[name]) for name in simulator.object_names])


def test_render_poses_matches_render_and_moves_objects(make_simulator) -> None:
    scene = scene_with_cameras()
    simulator = make_simulator(scene)
    still = simulator.render("front")
    poses = np.repeat(_scene_poses(simulator, scene)[None], 3, axis=0)
    poses[1, 0, :3] = (0.5, 0.0, 0.3)  # the block lifted to the middle of the view
    rgb, depth, seg = simulator.render_poses("front", poses)
    np.testing.assert_array_equal(rgb[0], still.rgb)
    np.testing.assert_array_equal(depth[0], still.depth)
    np.testing.assert_array_equal(seg[0], still.segmentation)
    np.testing.assert_array_equal(rgb[2], still.rgb)
    ys, xs = np.nonzero(seg[1] == 1)
    uv = np.stack([xs, ys], axis=1) + 0.5
    points = back_project(uv, depth[1][ys, xs], still.intrinsics, still.X_WC)
    assert np.abs(points - [0.5, 0.0, 0.3]).max() < 0.025 + 1e-3, "the block's pixels lie on the block at its new pose"
    # Skipped passes come back as None; the simulator's own state is untouched.
    rgb_only, no_depth, no_seg = simulator.render_poses("front", poses[:1], with_depth=False, with_segmentation=False)
    assert no_depth is None and no_seg is None
    np.testing.assert_array_equal(rgb_only[0], still.rgb)
    np.testing.assert_array_equal(simulator.render("front").rgb, still.rgb)


def lid_scene(initial_rad: float):
    """A fixed box with a lid hinged along its back edge (as in test_scene_features)."""
    from caster_core.specs import BoxShape, HingeSpec, ObjectSpec, SceneSpec

    base = ObjectSpec(name="base", shape=BoxShape(type="box", size=(0.2, 0.2, 0.1)), pose=(0.5, 0.25, 0.05, 1, 0, 0, 0), fixed=True)
    lid = ObjectSpec(
        name="lid", shape=BoxShape(type="box", size=(0.2, 0.2, 0.01)), pose=(0.5, 0.25, 0.105, 1, 0, 0, 0), mass_kg=0.2,
        rgba=(0.9, 0.3, 0.1, 1.0),
        attached=HingeSpec(parent="base", axis=(0.0, -1.0, 0.0), anchor=(-0.1, 0.0, 0.05), range_rad=(0.0, 1.5),
                           initial_rad=initial_rad),
    )
    return SceneSpec(objects=(base, lid))


def test_render_poses_places_hinged_parts_and_the_arm(make_simulator) -> None:
    camera = CameraSpec(name="side", width=96, height=72, position=(0.5, -0.6, 0.5), look_at=(0.5, 0.25, 0.1))
    shut = lid_scene(0.0).model_copy(update={"cameras": (camera,)})
    opened = lid_scene(1.2).model_copy(update={"cameras": (camera,)})
    simulator = make_simulator(shut)
    poses = _scene_poses(simulator, shut, {"lid": 1.2})[None]
    rgb, _, seg = simulator.render_poses("side", poses)
    reference = make_simulator(opened).render("side")
    assert np.mean(seg[0] != reference.segmentation) < 0.002
    assert np.mean(np.abs(rgb[0].astype(int) - reference.rgb.astype(int)) > 8) < 0.005
    arm = make_simulator(scene_with_cameras())
    poses = _scene_poses(arm, arm.built.scene)[None]
    q = arm.built.robot.home.copy()
    q[0] += 0.8
    home, _, _ = arm.render_poses("front", poses, None, with_depth=False, with_segmentation=False)
    turned, _, _ = arm.render_poses("front", poses, q, with_depth=False, with_segmentation=False)
    assert np.abs(turned[0].astype(int) - home[0].astype(int)).max() > 50, "robot_q turns the arm"


def test_render_poses_rejects_bad_poses(make_simulator) -> None:
    simulator = make_simulator(scene_with_cameras())
    with pytest.raises(BadInputError, match="object_poses must be"):
        simulator.render_poses("front", np.zeros((2, 2, 7)))
    bad = np.zeros((1, 3, 7))
    with pytest.raises(BadInputError, match="unit quaternions"):
        simulator.render_poses("front", bad)
    with pytest.raises(BadInputError, match="robot_q"):
        simulator.render_poses("front", np.tile([0.5, 0, 0.1, 1, 0, 0, 0], (1, 3, 1)), np.zeros(3))


def test_render_poses_repeats_equal_frames_exactly(make_simulator) -> None:
    scene = scene_with_cameras()
    simulator = make_simulator(scene)
    p0 = _scene_poses(simulator, scene)
    p1 = p0.copy()
    p1[0, :3] = (0.5, 0.0, 0.3)
    rgb, depth, seg = simulator.render_poses("front", np.stack([p0, p0, p1, p1]))
    alone, alone_depth, alone_seg = simulator.render_poses("front", p1[None])
    still = simulator.render("front")
    for t, (image, d, s) in enumerate([(still.rgb, still.depth, still.segmentation)] * 2 + [(alone[0], alone_depth[0], alone_seg[0])] * 2):
        np.testing.assert_array_equal(rgb[t], image)
        np.testing.assert_array_equal(depth[t], d)
        np.testing.assert_array_equal(seg[t], s)


@pytest.mark.parametrize("alpha, one_pass", [(1.0, True), (0.5, False)])
def test_render_poses_reads_depth_from_the_colour_pass_unless_something_is_transparent(
    make_simulator, monkeypatch, alpha, one_pass
) -> None:
    from caster_mujoco import rendering

    scene = scene_with_cameras()
    objects = list(scene.objects)
    objects[1] = objects[1].model_copy(update={"rgba": (*objects[1].rgba[:3], alpha)})  # the bowl
    scene = scene.model_copy(update={"objects": tuple(objects)})
    simulator = make_simulator(scene)
    original, readers = rendering.colour_pass_depth, []

    def spy(renderer, model):
        readers.append(original(renderer, model))
        return readers[-1]

    monkeypatch.setattr(rendering, "colour_pass_depth", spy)
    poses = np.repeat(_scene_poses(simulator, scene)[None], 3, axis=0)
    poses[1:, 0, :3] = (0.5, 0.0, 0.3)
    _, depth, _ = simulator.render_poses("front", poses, with_segmentation=False)
    assert len(readers) == 1 and (readers[0] is not None) == one_pass  # a transparent bowl writes no depth there
    monkeypatch.setattr(rendering, "colour_pass_depth", lambda renderer, model: None)  # the separate depth pass
    _, separate, _ = simulator.render_poses("front", poses, with_segmentation=False)
    np.testing.assert_array_equal(depth, separate)  # the same values either way
    np.testing.assert_array_equal(depth[0], simulator.render("front").depth)
