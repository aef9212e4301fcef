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
