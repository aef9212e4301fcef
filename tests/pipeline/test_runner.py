"""The pipeline runner end to end with the fakes of caster_core.testing: run, kill, resume."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from caster_core.depthfile import load_depth
from caster_core.errors import BadInputError, StageError
from caster_core.hooks import hookimpl, plugin_manager
from caster_core.pipeline.artifacts import load_video
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.runner import run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.plugin import Kind, PluginSpec
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fakes.perception import (
    FakeDepthEstimator,
    FakeDepthEstimatorConfig,
    FakeTracker,
    FakeTrackerConfig,
)
from caster_core.testing.fakes.video import FakeVideoGenerator, FakeVideoGeneratorConfig
from caster_core.types import Video

FAKES_ENV = {"CASTER_PLUGINS": "caster_core.testing.fakes:fake_specs"}
VOLATILE = {"manifest.json", "summary.json"}  # timings and platform


def write_spec(folder: Path, num_videos: int = 4, delay_s: float = 0.0, tracker: str = "fake_tracker", threshold: float = 0.5) -> Path:
    spec = {
        "format": 1,
        "name": "fake-e2e",
        "seed": 0,
        "task": "tiny_block_in_bowl",
        "num_videos": num_videos,
        "clock": {"num_frames": 24, "fps": 24},
        "stages": {
            "simulator": {"plugin": "fake_simulator"},
            "video_generator": {"plugin": "fake_video", "delay_s": delay_s},
            "validator": {"plugin": "fake_validator", "threshold": threshold},
            "tracker": {"plugin": tracker},
            "feature_extractor": {"plugin": "fake_features"},
        },
    }
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def artifact_hashes(run_dir: Path) -> dict[str, str]:
    return {
        str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run_dir.rglob("*")) if p.is_file() and p.name not in VOLATILE
    }


class FailingTracker(FakeTracker):
    """Tracks seed 0, then fails: a stage error in the middle of a stage."""

    def track(self, video, observation, task):
        if video.provenance["seed"] >= 1:
            raise RuntimeError("lost the object")
        return super().track(video, observation, task)


FAILING_TRACKER = PluginSpec(kind=Kind.TRACKER, name="failing_tracker", factory=FailingTracker, config=FakeTrackerConfig)


@pytest.fixture
def registry() -> Registry:
    return Registry.from_specs([*fake_specs(), FAILING_TRACKER])


def test_run_writes_a_complete_run_directory(tmp_path, registry):
    resolved = load_pipeline(write_spec(tmp_path), registry)
    result = run_pipeline(resolved, registry, tmp_path / "run")
    run = tmp_path / "run"
    assert (run / "spec.yaml").is_file() and (run / "task.yaml").is_file() and (run / "observation.png").is_file()
    manifest = read_json(run / "manifest.json")
    assert manifest["status"] == "finished" and manifest["seed"] == 0 and manifest["caster_core_version"]
    assert manifest["plugins"]["tracker"] == {"plugin": "fake_tracker", "kind": "tracker", "distribution": "(in-process)", "version": ""}
    assert all(stage["status"] == "finished" for stage in manifest["stages"].values())
    assert sorted(result.videos) == [0, 1, 2, 3]
    assert len(list((run / "video_generator").glob("seed_*.mp4"))) == 4
    assert result.kept == [s for s, v in result.verdicts.items() if v.passed]
    assert result.reference is not None and result.reference.reference.shape == (24, 3)
    assert yaml.safe_load((run / "spec.yaml").read_text())["stages"]["validator"]["threshold"] == 0.5


def test_first_video_seed_moves_the_seeds_the_run_generates(tmp_path, registry):
    spec = yaml.safe_load(write_spec(tmp_path, num_videos=3).read_text())
    spec["first_video_seed"] = 100
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    result = run_pipeline(load_pipeline(tmp_path / "spec.yaml", registry), registry, tmp_path / "run")
    assert sorted(result.videos) == [100, 101, 102]
    assert [v.provenance["seed"] for _, v in sorted(result.videos.items())] == [100, 101, 102]
    assert sorted(p.name for p in (tmp_path / "run" / "video_generator").glob("seed_*.mp4")) == [
        "seed_100.mp4", "seed_101.mp4", "seed_102.mp4"]


def test_same_spec_same_artifacts_and_resume_computes_nothing(tmp_path, registry):
    resolved = load_pipeline(write_spec(tmp_path), registry)
    run_pipeline(resolved, registry, tmp_path / "a")
    run_pipeline(resolved, registry, tmp_path / "b")
    assert artifact_hashes(tmp_path / "a") == artifact_hashes(tmp_path / "b")
    again = run_pipeline(resolved, registry, tmp_path / "a", resume=True)
    assert all(s["computed"] == 0 for s in again.summary["stages"].values())
    assert artifact_hashes(tmp_path / "a") == artifact_hashes(tmp_path / "b")


def test_a_resumed_run_decodes_a_video_only_when_a_stage_needs_it(tmp_path, registry, monkeypatch):
    from caster_core.pipeline import artifacts

    resolved = load_pipeline(write_spec(tmp_path), registry)
    run_pipeline(resolved, registry, tmp_path / "run")
    decoded = []
    real_load = artifacts.load_video
    monkeypatch.setattr(artifacts, "load_video", lambda folder, stem: decoded.append(stem) or real_load(folder, stem))
    again = run_pipeline(resolved, registry, tmp_path / "run", resume=True)
    assert decoded == []  # every stage after the videos was cached
    assert again.videos[0].num_frames == 24 and decoded == ["seed_000"]
    (tmp_path / "run" / "tracker" / "seed_001.record.json").unlink()
    run_pipeline(resolved, registry, tmp_path / "run", resume=True)
    assert decoded[1:] == ["seed_001"]  # the tracker recomputes that one video, from its file


def test_existing_run_directory_needs_resume(tmp_path, registry):
    resolved = load_pipeline(write_spec(tmp_path), registry)
    run_pipeline(resolved, registry, tmp_path / "run")
    with pytest.raises(BadInputError, match="already holds a run"):
        run_pipeline(resolved, registry, tmp_path / "run")


def test_changed_config_recomputes_only_downstream(tmp_path, registry):
    run_pipeline(load_pipeline(write_spec(tmp_path), registry), registry, tmp_path / "run")
    changed = load_pipeline(write_spec(tmp_path, threshold=0.6), registry)
    stages = run_pipeline(changed, registry, tmp_path / "run", resume=True).summary["stages"]
    assert stages["video_generator"]["computed"] == 0
    assert stages["validator"]["computed"] == 4


def test_edited_artifact_is_recomputed_on_resume(tmp_path, registry):
    resolved = load_pipeline(write_spec(tmp_path), registry)
    run_pipeline(resolved, registry, tmp_path / "run")
    before = artifact_hashes(tmp_path / "run")
    (tmp_path / "run" / "tracker" / "seed_002.npz").write_bytes(b"garbage")
    stages = run_pipeline(resolved, registry, tmp_path / "run", resume=True).summary["stages"]
    assert stages["tracker"]["computed"] == 1
    assert artifact_hashes(tmp_path / "run") == before


def test_stage_error_names_stage_and_plugin_and_keeps_finished_work(tmp_path, registry):
    resolved = load_pipeline(write_spec(tmp_path, tracker="failing_tracker"), registry)
    with pytest.raises(StageError) as info:
        run_pipeline(resolved, registry, tmp_path / "run")
    assert info.value.stage == "tracker" and info.value.plugin == "failing_tracker"
    assert "stage 'tracker' (plugin 'failing_tracker') failed: RuntimeError: lost the object" in info.value.message
    manifest = read_json(tmp_path / "run" / "manifest.json")
    assert manifest["status"] == "failed"
    assert manifest["stages"]["tracker"]["status"] == "failed"
    assert manifest["stages"]["video_generator"]["status"] == "finished"
    assert (tmp_path / "run" / "tracker" / "seed_000.record.json").is_file()
    # the chain validator -> tracker stopped at the failing video: the later ones were not validated
    assert manifest["stages"]["validator"]["status"] == "stopped"
    validated = manifest["stages"]["validator"]["items"]
    assert 1 <= validated < 4
    # Finished work is intact: a resume with a working tracker computes only what is missing.
    fixed = load_pipeline(write_spec(tmp_path), registry)
    stages = run_pipeline(fixed, registry, tmp_path / "run", resume=True).summary["stages"]
    assert stages["video_generator"]["computed"] == 0
    assert stages["validator"]["cached"] == validated and stages["validator"]["computed"] == 4 - validated


def test_observers_see_every_stage(tmp_path, registry):
    seen = []

    class Observer:
        @hookimpl
        def caster_stage_finished(self, run_dir, stage, plugin, duration_s, cached, computed):
            seen.append((stage, plugin, cached, computed))

        @hookimpl
        def caster_run_finished(self, run_dir, summary):
            seen.append(("run", summary["pipeline"]))

    hooks = plugin_manager(extra=[Observer()], load_entry_points=False)
    run_pipeline(load_pipeline(write_spec(tmp_path, num_videos=2), registry), registry, tmp_path / "run", hooks=hooks)
    assert [s[0] for s in seen] == ["video_generator", "validator", "tracker", "feature_extractor", "run"]
    assert seen[0] == ("video_generator", "fake_video", 0, 2)


def caster(*args: str, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, **FAKES_ENV}
    env.pop("CASTER_DEBUG", None)
    return subprocess.Popen(
        [sys.executable, "-c", "from caster_core.cli.main import entry_point; entry_point()", *args],
        cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_killed_run_resumes_to_the_same_result(tmp_path):
    spec = write_spec(tmp_path, num_videos=6, delay_s=0.3)
    reference = caster("pipeline", "run", str(spec), "--out", "reference", cwd=tmp_path)
    assert reference.wait(timeout=120) == 0, reference.stderr.read()

    victim = caster("pipeline", "run", str(spec), "--out", "victim", cwd=tmp_path)
    records = tmp_path / "victim" / "video_generator"
    deadline = time.monotonic() + 60
    while len(list(records.glob("*.record.json"))) < 2:
        assert victim.poll() is None, "the run ended before it could be killed"
        assert time.monotonic() < deadline, "the run made no progress"
        time.sleep(0.02)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    finished = len(list(records.glob("*.record.json")))
    assert 2 <= finished < 6
    assert read_json(tmp_path / "victim" / "manifest.json")["status"] == "running"

    resumed = caster("pipeline", "run", str(spec), "--out", "victim", "--resume", cwd=tmp_path)
    out, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    summary = read_json(tmp_path / "victim" / "summary.json")
    assert summary["stages"]["video_generator"]["cached"] == finished
    assert summary["stages"]["video_generator"]["computed"] == 6 - finished
    assert artifact_hashes(tmp_path / "victim") == artifact_hashes(tmp_path / "reference")


def test_observation_from_a_file(tmp_path, registry):
    from caster_core.pipeline.artifacts import save_observation
    from caster_core.testing.fixtures import tiny_task

    twin = registry.create("simulator", "fake_simulator")
    twin.load(tiny_task().scene)
    observation = twin.render("front")
    save_observation(tmp_path, observation)
    spec = yaml.safe_load(write_spec(tmp_path, num_videos=2).read_text())
    del spec["stages"]["simulator"]
    spec["observation"] = "observation.npz"
    path = tmp_path / "from-file.yaml"
    path.write_text(yaml.safe_dump(spec))
    resolved = load_pipeline(path, registry)
    assert resolved.spec.observation == tmp_path / "observation.npz"
    result = run_pipeline(resolved, registry, tmp_path / "run")
    assert (result.observation.rgb == observation.rgb).all()
    assert result.videos[0].frames.shape == (24, *observation.rgb.shape)
    assert result.reference is not None


def test_failure_outside_a_stage_marks_the_manifest(tmp_path, registry):
    spec = write_spec(tmp_path, num_videos=2)
    # A colour no fake video shows: nothing is kept, so features cannot be fitted.
    resolved = load_pipeline(spec, registry, ["stages.validator.square_rgb=[0, 255, 0]", "stages.validator.tolerance=0"])
    with pytest.raises(StageError, match="no video passed validation"):
        run_pipeline(resolved, registry, tmp_path / "run")
    manifest = read_json(tmp_path / "run" / "manifest.json")
    assert manifest["status"] == "failed" and "no video passed validation" in manifest["error"]


def test_config_files_are_part_of_the_cache_key(tmp_path):
    from pydantic import Field

    from caster_core.pipeline.runner import config_file_hashes
    from caster_core.specs import PluginConfig

    class Inputs(PluginConfig):
        clip: Path = Field(description="a file")
        frames: Path = Field(description="a folder")
        pattern: Path = Field(description="a family of files")
        missing: Path | None = Field(default=None, description="absent")

    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "0.png").write_bytes(b"a")
    (tmp_path / "clip.mp4").write_bytes(b"b")
    for seed in range(2):
        (tmp_path / f"seed_{seed:03d}.mp4").write_bytes(bytes([seed]))
    config = Inputs(clip=tmp_path / "clip.mp4", frames=tmp_path / "frames",
                    pattern=tmp_path / "seed_{seed:03d}.mp4", missing=tmp_path / "nope.mp4")
    before = config_file_hashes(config)
    assert sorted(Path(p).name for p in before) == ["0.png", "clip.mp4", "seed_000.mp4", "seed_001.mp4"]
    (tmp_path / "seed_001.mp4").write_bytes(b"edited")
    assert config_file_hashes(config) != before


def test_without_a_clock_the_task_clock_is_used(tmp_path, registry):
    from caster_core.testing.fixtures import tiny_task

    spec = yaml.safe_load(write_spec(tmp_path, num_videos=1).read_text())
    del spec["clock"]
    del spec["stages"]["tracker"], spec["stages"]["feature_extractor"]
    path = tmp_path / "task-clock.yaml"
    path.write_text(yaml.safe_dump(spec))
    result = run_pipeline(load_pipeline(path, registry), registry, tmp_path / "run")
    clock = tiny_task().clock
    assert result.videos[0].num_frames == clock.num_frames and result.videos[0].fps == clock.fps


class DepthlessVideo(FakeVideoGenerator):
    """The fake video without its depth, so the depth_estimator stage runs."""

    def generate(self, task, observation, seed, num_frames, fps):
        video = super().generate(task, observation, seed, num_frames, fps)
        return Video(frames=video.frames, fps=video.fps, depth=None, provenance=video.provenance)


class MetricFakeDepth(FakeDepthEstimator):
    depth_kind = "metric"


@pytest.mark.parametrize("estimator, key", [("fake_depth", "first_f16"), ("metric_fake_depth", "first_mm")])
def test_estimated_depth_is_stored_by_the_estimators_depth_kind(tmp_path, estimator, key):
    registry = Registry.from_specs([
        *fake_specs(),
        PluginSpec(kind=Kind.VIDEO_GENERATOR, name="depthless_video", factory=DepthlessVideo, config=FakeVideoGeneratorConfig),
        PluginSpec(kind=Kind.DEPTH_ESTIMATOR, name="metric_fake_depth", factory=MetricFakeDepth, config=FakeDepthEstimatorConfig),
    ])
    spec = yaml.safe_load(write_spec(tmp_path, num_videos=2).read_text())
    spec["stages"] = {
        "simulator": {"plugin": "fake_simulator"},
        "video_generator": {"plugin": "depthless_video"},
        "depth_estimator": {"plugin": estimator, "constant_depth_m": 1.2345},
        "tracker": {"plugin": "fake_tracker"},
    }
    path = tmp_path / "depth.yaml"
    path.write_text(yaml.safe_dump(spec))
    run_pipeline(load_pipeline(path, registry), registry, tmp_path / "run")
    sidecar = tmp_path / "run" / "depth_estimator" / "seed_001.depth.npz"
    with np.load(sidecar) as data:
        assert key in data.files
    depth = load_depth(sidecar)
    assert depth.dtype == np.float32 and depth.shape == (24, *load_video(tmp_path / "run" / "video_generator", "seed_001").frames.shape[1:3])
    np.testing.assert_allclose(depth, 1.2345, atol=0.0005)  # mm, or float16 (2**-10 steps at 1-2)
    assert not (tmp_path / "run" / "video_generator" / "seed_001.depth.npz").exists()
