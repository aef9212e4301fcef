"""The scripted generator: contracts, the error knobs doing what they say, no ground truth in
the Video, the truth sidecar in a pipeline run."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import yaml

from caster_core.geometry import quat_angle
from caster_core.pipeline.artifacts import load_video, save_video
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.runner import run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fixtures import tiny_task
from caster_core.truthfile import load_truth
from caster_core.types import GroundTruth, Video
from caster_scripted_video.generator import ScriptedVideoGenerator
from caster_scripted_video.script import make_script
from caster_scripted_video.specs import KNOBS, PROFILES, SCRIPTED, ScriptedConfig

T, FPS = 121, 24.0
VIEW = np.array([1.2, 0.0, 0.6])
ZERO = dict(PROFILES["ideal"])


def knobs(**overrides: float) -> dict[str, float]:
    return {**ZERO, **overrides}


def script(seed: int = 0, task=None, **overrides: float):
    return make_script(task or tiny_task(), seed, T, FPS, knobs(**overrides), VIEW)


@parametrize_with_contracts(SCRIPTED)
def test_contract(contract) -> None:
    contract()


def test_every_knob_is_a_config_field_and_in_every_profile() -> None:
    fields = ScriptedConfig.model_fields
    for name in KNOBS:
        assert name in fields and fields[name].description
        assert all(name in profile for profile in PROFILES.values())
    config = ScriptedConfig(profile="poor", wrong_goal_rate=0.0)
    assert config.knobs()["wrong_goal_rate"] == 0.0
    assert config.knobs()["teleport_rate"] == PROFILES["poor"]["teleport_rate"]


def test_zero_noise_reproduces_the_nominal_motion_exactly() -> None:
    task = tiny_task()
    for seed in range(5):
        s = script(seed)
        np.testing.assert_array_equal(s.poses, s.nominal)
        assert not s.wrong_goal
        assert not any(flag.any() for label, flag in s.flags.items() if label != "hand")
        block, bowl = s.names.index("block"), s.names.index("bowl")
        # The nominal strategy starts at the scene and ends on the bowl.
        np.testing.assert_allclose(s.poses[0, block], task.scene.object("block").pose, atol=1e-12)
        end = s.poses[-1, block, :3]
        assert np.linalg.norm(end[:2] - s.poses[0, bowl, :2]) < 0.08
        assert end[2] == pytest.approx(0.04 + 0.025, abs=0.003)
        # Objects that should stay still do not move at all.
        for m in (bowl, s.names.index("mug")):
            assert np.array_equal(s.poses[:, m], np.repeat(s.poses[:1, m], T, axis=0))
    # Strategies vary with the seed: apex height and path.
    apexes = {float(script(seed).poses[:, 0, 2].max()) for seed in range(5)}
    assert len(apexes) == 5


def test_wrong_goal_rate_matches_its_setting() -> None:
    rate, n = 0.3, 200
    results = [script(seed, wrong_goal_rate=rate) for seed in range(n)]
    count = sum(r.wrong_goal for r in results)
    sigma = np.sqrt(n * rate * (1 - rate))
    assert abs(count - n * rate) < 3.5 * sigma, count
    for r in results[:40]:
        away = np.linalg.norm(r.poses[-1, 0, :2] - r.poses[0, 1, :2])
        assert (away > 0.15) == r.wrong_goal, (away, r.wrong_goal)
        assert r.flags["wrong_goal"].any() == r.wrong_goal
    assert not any(script(seed, wrong_goal_rate=0.0).wrong_goal for seed in range(50))
    assert all(script(seed, wrong_goal_rate=1.0).wrong_goal for seed in range(50))


def test_other_rates_match_their_settings() -> None:
    n = 200
    for knob, label, rate in (("teleport_rate", "teleport", 0.2), ("float_rate", "float", 0.4),
                              ("interpenetration_rate", "interpenetration", 0.1)):
        extra = {"teleport_distance_m": 0.1, "float_height_m": 0.05, "interpenetration_depth_m": 0.02}
        count = sum(script(seed, **{knob: rate}, **extra).flags[label].any() for seed in range(n))
        assert abs(count - n * rate) < 3.5 * np.sqrt(n * rate * (1 - rate)), (knob, count)


def test_teleport_is_a_jump_and_back() -> None:
    for seed in range(5):
        calm = script(seed)
        glitch = script(seed, teleport_rate=1.0, teleport_distance_m=0.1)
        steps = np.linalg.norm(np.diff(glitch.poses[:, 0, :3], axis=0), axis=1)
        frames = np.flatnonzero(glitch.flags["teleport"])
        assert 3 <= frames.size <= 10 and np.all(np.diff(frames) == 1)
        assert steps[frames[0] - 1] > 0.08, "a jump into the glitch"
        assert np.abs(np.linalg.norm(glitch.poses[frames, 0, :3] - calm.poses[frames, 0, :3], axis=1) - 0.1).max() < 1e-9
        outside = np.ones(T, bool)
        outside[frames] = False
        np.testing.assert_array_equal(glitch.poses[outside], calm.poses[outside])
        # The hand does not follow the jump.
        np.testing.assert_array_equal(glitch.palm, calm.palm)


def test_still_objects_move_only_when_that_knob_is_on() -> None:
    for seed in range(10):
        moved = script(seed, still_motion_rate=1.0, still_motion_m=0.05)
        for name in ("bowl", "mug"):
            m = moved.names.index(name)
            shift = np.linalg.norm(moved.poses[-1, m, :3] - moved.poses[0, m, :3])
            assert shift == pytest.approx(0.05, abs=1e-9)
            assert moved.flags[f"still_motion:{name}"].any()
        off = script(seed, still_motion_rate=0.0, still_motion_m=0.05, path_noise_m=0.01, wrong_goal_rate=1.0)
        for name in ("bowl", "mug"):
            m = off.names.index(name)
            assert np.array_equal(off.poses[:, m], np.repeat(off.poses[:1, m], T, axis=0))


def test_sinking_and_floating_change_the_goal_height() -> None:
    for seed in range(5):
        nominal = script(seed).poses[-1, 0, :3]
        sunk = script(seed, interpenetration_rate=1.0, interpenetration_depth_m=0.02)
        floating = script(seed, float_rate=1.0, float_height_m=0.05)
        np.testing.assert_allclose(sunk.poses[-1, 0, :3], nominal - [0, 0, 0.02], atol=1e-12)
        np.testing.assert_allclose(floating.poses[-1, 0, :3], nominal + [0, 0, 0.05], atol=1e-12)
        np.testing.assert_array_equal(sunk.nominal, script(seed).poses)
        assert sunk.flags["interpenetration"][-1] and not sunk.flags["interpenetration"][0]
        assert floating.flags["float"][-1]


def test_path_orientation_and_timing_noise_have_their_size() -> None:
    deviations, angles = [], []
    for seed in range(20):
        noisy = script(seed, path_noise_m=0.01, orientation_noise_rad=0.1)
        carried = noisy.flags["path_noise"]
        deviations.append(noisy.poses[carried, 0, :3] - noisy.nominal[carried, 0, :3])
        angles.append(quat_angle(noisy.poses[carried, 0, 3:], noisy.nominal[carried, 0, 3:]))
        np.testing.assert_array_equal(noisy.poses[0], noisy.nominal[0])  # at rest: the observation
    std = np.concatenate(deviations).std(axis=0)
    assert np.all((std > 0.003) & (std < 0.012)), std  # 0.01 m times the carry envelope (mean square 1/2)
    assert 0.03 < np.concatenate(angles).mean() < 0.2
    warped = script(3, timing_jitter_s=0.3)
    calm = script(3)
    np.testing.assert_array_equal(warped.poses[0], calm.poses[0])
    np.testing.assert_allclose(warped.poses[-1], calm.poses[-1], atol=1e-9)
    assert warped.flags["timing_jitter"].any()
    assert np.abs(warped.poses[:, 0, :3] - calm.poses[:, 0, :3]).max() > 0.01
    # The same positions are visited, on another clock: the apex height is kept.
    assert warped.poses[:, 0, 2].max() == pytest.approx(calm.poses[:, 0, 2].max(), abs=0.005)


@pytest.fixture(scope="module")
def rendered():
    """A scene observation of the tiny task (its 64x48 camera) and a generator factory."""
    registry = Registry.discover()
    simulator = registry.create("simulator", "mujoco")
    task = tiny_task()
    simulator.load(task.scene)
    return task, simulator.render(task.scene.cameras[0].name), simulator


def test_video_carries_no_ground_truth(rendered) -> None:
    task, observation, _ = rendered
    generator = ScriptedVideoGenerator(ScriptedConfig(profile="poor", wrong_goal_rate=0.5))
    seen, rests = [], []
    for seed in range(4):
        video, truth = generator.generate_with_truth(task, observation, seed, 16, 12.0)
        assert isinstance(video, Video) and isinstance(truth, GroundTruth)
        names = {f.name for f in dataclasses.fields(video)} | set(vars(video))
        assert not names & {"truth", "ground_truth", "object_poses", "hand_poses", "error_flags", "wrong_goal"}
        text = json.dumps(dict(video.provenance))
        for word in ("wrong_goal\":", "object_poses", "error_flags", "events", "strategy", "teleport\":"):
            assert word not in text, word
        assert set(video.provenance) == set(generator.generate(task, observation, seed, 16, 12.0).provenance)
        np.testing.assert_array_equal(generator.generate(task, observation, seed, 16, 12.0).frames, video.frames)
        seen.append(truth.wrong_goal)
        rests.append({k: v for k, v in video.provenance.items() if k != "seed"})
    assert True in seen and False in seen
    assert all(rest == rests[0] for rest in rests), "provenance must not depend on what happened in the video"


def test_frames_show_the_script(rendered) -> None:
    task, observation, simulator = rendered
    generator = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", hand=False, texture=False))
    video, truth = generator.generate_with_truth(task, observation, 0, 16, 12.0)
    expected, _, _ = simulator.render_poses(task.scene.cameras[0].name, truth.nominal_poses, None)
    np.testing.assert_array_equal(video.frames, expected)  # observation view, nominal motion
    np.testing.assert_array_equal(video.frames[0], observation.rgb)
    handed = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", texture=False)).generate(task, observation, 0, 16, 12.0)
    differs = np.abs(handed.frames.astype(int) - video.frames.astype(int)).reshape(16, -1).max(axis=1) > 40
    np.testing.assert_array_equal(differs, truth.hand_visible)


def test_depth_modes(rendered) -> None:
    task, observation, _ = rendered
    true = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", depth="metric", hand=False)).generate(task, observation, 0, 9, 12.0)
    np.testing.assert_allclose(true.depth[0], observation.depth, atol=1e-6)
    mono = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", depth="monocular", hand=False, depth_noise=0.0))
    video = mono.generate(task, observation, 0, 9, 12.0)
    known = true.depth > 0
    a, b = np.polyfit(true.depth[known], video.depth[known], 1)
    assert 0.5 <= a <= 2.0 and 0.0 <= b <= 0.5
    np.testing.assert_allclose(video.depth[known], a * true.depth[known] + b, atol=1e-4)
    assert abs(a - 1.0) > 1e-3 or abs(b) > 1e-3, "scale and shift are not the identity"
    assert ScriptedVideoGenerator(ScriptedConfig()).generate(task, observation, 0, 9, 12.0).depth is None


def test_monocular_noise_is_one_per_pixel_field_for_the_clip(rendered, tmp_path) -> None:
    task, observation, _ = rendered
    clean = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", depth="monocular", hand=False, depth_noise=0.0))
    noisy = ScriptedVideoGenerator(ScriptedConfig(profile="ideal", depth="monocular", hand=False, depth_noise=0.05))
    exact = clean.generate(task, observation, 3, 9, 12.0).depth  # a * depth + b: the same a, b for the seed
    video = noisy.generate(task, observation, 3, 9, 12.0)
    assert video.depth.dtype == np.float32 and video.depth.shape == exact.shape
    np.testing.assert_array_equal(video.depth > 0, exact > 0)  # 0 stays 0
    known = np.all(exact > 0, axis=0)
    factor = video.depth[:, known] / exact[:, known]  # 1 + noise, per frame and pixel
    np.testing.assert_allclose(factor, np.broadcast_to(factor[0], factor.shape), rtol=1e-5)  # the same in every frame
    assert 0.035 < factor[0].std() < 0.065 and abs(factor[0].mean() - 1.0) < 0.01  # depth_noise: 0.05
    assert not np.allclose(noisy.generate(task, observation, 4, 9, 12.0).depth[0][known], video.depth[0][known])
    # its provenance (depth: monocular) makes the stored form float16
    save_video(tmp_path, "seed_003", video)
    with np.load(tmp_path / "seed_003.depth.npz") as data:
        assert str(data["kind"]) == "relative" and "first_f16" in data.files  # monocular: float16
    np.testing.assert_allclose(load_video(tmp_path, "seed_003").depth, video.depth, rtol=2.0**-11)


def test_pipeline_saves_the_truth_beside_the_video(tmp_path) -> None:
    registry = Registry.discover().merged(Registry.from_specs(fake_specs()))
    spec = {
        "format": 1, "name": "scripted-truth", "task": "tiny_block_in_bowl", "num_videos": 2,
        "clock": {"num_frames": 12, "fps": 12},
        "stages": {"simulator": {"plugin": "mujoco"}, "video_generator": {"plugin": "scripted", "profile": "poor"}},
    }
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    result = run_pipeline(load_pipeline(path, registry), registry, tmp_path / "run")
    folder = tmp_path / "run" / "video_generator"
    record = read_json(folder / "seed_001.record.json")
    assert any(name.endswith("seed_001.truth.npz") for name in record["files"])
    truth = load_truth(folder, "seed_001")
    assert truth.object_poses.shape == (12, 3, 7) and truth.num_frames == 12
    assert '"wrong_goal":' not in json.dumps(dict(result.videos[1].provenance))
    assert result.videos[1].num_frames == 12


PAPER_TASKS = ("banana_in_pan", "pour_cup", "block_in_basket", "pour_kettle", "plate_orange", "pile_blocks", "stack_bowl",
               "cover_bucket", "close_lid", "pick_without_collision", "toast_bread", "draw_on_whiteboard")


@pytest.fixture(scope="module")
def paper_tasks():
    from caster_core.tasks import resolve_task, task_names

    registry = Registry.discover()
    if not set(PAPER_TASKS) <= set(task_names(registry)):
        pytest.skip("the paper task suite (plugins/caster-tasks) is not installed")
    return {name: resolve_task(name, registry) for name in PAPER_TASKS}


@pytest.mark.parametrize("name", PAPER_TASKS)
def test_strategies_succeed_and_wrong_goals_fail_on_the_paper_tasks(paper_tasks, name) -> None:
    """The nominal strategy of every paper task meets the task's own success predicate for
    every seed; a wrong-goal video never does."""
    from caster_core.predicates import evaluate

    task = paper_tasks[name]
    for label, settings, expected in (("ideal", {}, True), ("wrong goal", {"wrong_goal_rate": 1.0}, False)):
        scripts = [script(seed, task=task, **settings) for seed in range(6)]
        poses = np.stack([s.poses for s in scripts])
        report = evaluate(task.success, task, scripts[0].names, poses, np.zeros(poses.shape[:1] + poses.shape[2:3]))
        for row, passed in enumerate(report.passed):
            assert bool(passed) == expected, f"{name}, {label}, seed {row}: {report.explain(row)}"


class LeakyScripted(ScriptedVideoGenerator):
    """Broken on purpose: puts the wrong-goal answer into the provenance."""

    def generate_with_truth(self, task, observation, seed, num_frames, fps):  # noqa: ANN001, ANN201 - test double
        video, truth = super().generate_with_truth(task, observation, seed, num_frames, fps)
        leaked = Video(frames=video.frames, fps=video.fps, depth=video.depth,
                       provenance={**video.provenance, "wrong_goal": truth.wrong_goal})
        return leaked, truth


def test_ground_truth_check_catches_a_leak() -> None:
    from caster_core.plugin import PluginSpec
    from caster_core.testing.contracts.base import checks_for, run_check

    broken = PluginSpec(kind=SCRIPTED.kind, name="leaky_scripted", factory=LeakyScripted, config=ScriptedConfig,
                        capabilities=SCRIPTED.capabilities)
    check = next(c for c in checks_for(broken) if c.name == "video_generator.ground_truth_matches_video")
    result = run_check(check, broken)
    assert not result.passed and "provenance carries ground truth" in result.message


def test_vanish_and_morph_change_the_look_not_the_motion() -> None:
    for seed in range(3):
        plain = script(seed)
        for label in ("vanish", "morph"):
            changed = script(seed, **{f"{label}_rate": 1.0, f"{label}_duration_s": 0.5})
            np.testing.assert_array_equal(changed.poses, plain.poses)
            frames = np.flatnonzero(changed.flags[label])
            assert len(frames) == 12 and np.all(np.diff(frames) == 1) and frames[0] > 0
            assert changed.events[label]["object"] == "block" and not plain.flags[label].any()
    # the appearance streams come after the others: the rest of a video is the same with them on
    assert script(0, teleport_rate=1.0, teleport_distance_m=0.05, vanish_rate=1.0).events["teleport"] == \
        script(0, teleport_rate=1.0, teleport_distance_m=0.05).events["teleport"]


def test_a_vanished_object_is_not_drawn_and_a_morphed_one_changes_colour() -> None:
    registry = Registry.discover()
    task = registry.create("task_suite", "paper").load("banana_in_pan")
    simulator = registry.create("simulator", "mujoco")
    simulator.load(task.scene)
    observation = simulator.render("front")
    banana = observation.segmentation == {v: k for k, v in observation.labels.items()}["banana"]
    colour0 = observation.rgb[banana].mean(axis=0)
    for label in ("vanish", "morph"):
        generator = registry.create("video_generator", "scripted", {
            "profile": "ideal", f"{label}_rate": 1.0, "hand": False, "texture": False, "visibility_truth": True})
        video, truth = generator.generate_with_truth(task, observation, 0, 61, FPS)
        frames = np.flatnonzero(truth.error_flags[label])
        assert frames.size and truth.metadata["events"][label]["object"] == "banana"
        occluded = truth.error_flags["occluded:banana"]
        if label == "vanish":
            assert occluded[frames].all() and not occluded[0]
        else:
            t = int(frames[0])
            pixels = video.frames[t].reshape(-1, 3)
            assert not occluded[frames].any()
            yellow = np.linalg.norm(pixels.astype(float) - colour0, axis=1) < 40
            assert yellow.sum() < 0.2 * banana.sum()  # the banana's colour is gone from the frame
