"""The optimizer stage end to end: runs seeded by videos, selection, evaluation worlds, files.

The twin is the real ``mujoco`` plugin and the optimizers the real ``cem`` / ``replay`` (built
through the registry: the core never imports them); videos, tracks and features come from the
fakes of caster_core.testing, on the tiny task with a 3 s clock so each test stays short.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.runner import RunResult, run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.registry import Registry
from caster_core.trajectoryfile import read_trajectory

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def registry(twin_registry: Registry) -> Registry:
    return twin_registry


def spec(folder: Path, optimizer: dict[str, Any], runs: int = 3, num_videos: int = 2) -> Path:
    data = {
        "format": 1, "name": "transfer", "seed": 0, "task": "tiny_block_in_bowl", "num_videos": num_videos,
        "clock": {"num_frames": 72, "fps": 24},
        "transfer": {"runs": runs, "executions": 2, "control_points": 6},
        "stages": {
            "simulator": {"plugin": "mujoco"},
            "video_generator": {"plugin": "fake_video"},
            "tracker": {"plugin": "fake_tracker"},
            "feature_extractor": {"plugin": "fake_features"},
            "optimizer": optimizer,
        },
    }
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run(folder: Path, registry: Registry, optimizer: dict[str, Any], resume: bool = False, **kwargs: Any) -> RunResult:
    resolved = load_pipeline(spec(folder, optimizer, **kwargs), registry)
    return run_pipeline(resolved, registry, folder / "run", resume=resume)


CEM = {"plugin": "cem", "population": 4, "iterations": 1}


@pytest.fixture(scope="module")
def cem_run(tmp_path_factory: pytest.TempPathFactory, registry: Registry) -> tuple[Path, RunResult]:
    folder = tmp_path_factory.mktemp("cem")
    return folder, run(folder, registry, CEM)


def test_each_run_is_seeded_by_its_own_video_and_a_missing_video_is_a_failed_run(cem_run) -> None:
    _, result = cem_run
    assert [result.runs[r]["video_seed"] for r in (0, 1, 2)] == [0, 1, None]
    assert result.runs[2] == {**result.runs[2], "status": "failed", "reason": "no retained video for run 2 (2 retained)"}
    summary = result.summary["transfer"]
    assert summary["num_runs"] == 3 and summary["num_without_trajectory"] == 1 and summary["num_executions"] == 4
    assert summary["failed_runs"] == {"run_002": "no retained video for run 2 (2 retained)"}
    failures = summary["failures"]
    assert failures["no_trajectory"] == 1 and sum(v for k, v in failures.items() if k != "no_trajectory") == 4
    assert failures["success"] == sum(x["success"] for r in (0, 1) for x in result.runs[r]["executions"])
    scores = [result.runs[r]["success_rate"] for r in (0, 1, 2)]
    assert summary["run_scores"] == scores and summary["mean"] == pytest.approx(np.mean(scores))


def test_searching_optimizers_execute_feasible_rows_of_the_final_population(cem_run) -> None:
    folder, result = cem_run
    for r in (0, 1):
        with np.load(folder / "run" / "optimizer" / f"run_{r:03d}.npz") as saved:
            population, costs, violations, chosen = saved["population"], saved["costs"], saved["violations"], saved["chosen"]
            assert population.shape == (4, 6 * 6 + 1) and saved["seed_path"].shape == (72, 7)
            assert saved["seed_gripper"].shape == (72,)
        executions = result.runs[r]["executions"]
        assert [x["population_row"] for x in executions] == chosen.tolist()
        for x in executions:
            assert violations[x["population_row"]] == 0.0 and x["cost"] == costs[x["population_row"]]
            assert isinstance(x["success"], bool) and x["reason"]


def test_every_execution_writes_a_controller_trajectory_on_the_clock(cem_run) -> None:
    folder, result = cem_run
    trajectory = read_trajectory(folder / "run" / "optimizer" / "run_000_exec_1")
    assert trajectory.joint_positions.shape == (72, 7) and trajectory.tcp_poses_W.shape == (72, 7)
    assert trajectory.fps == 24.0 and trajectory.provenance["run"] == 0 and trajectory.provenance["execution"] == 1
    assert np.all((trajectory.gripper_commands >= 0) & (trajectory.gripper_commands <= 1))


def test_evaluation_worlds_depend_on_seed_run_and_execution_only(cem_run, tmp_path: Path, registry: Registry) -> None:
    _, result = cem_run
    worlds = [x["world"] for r in (0, 1) for x in result.runs[r]["executions"]]
    assert len({repr(w) for w in worlds}) == 4  # each execution its own world
    replayed = run(tmp_path, registry, {"plugin": "replay"}, runs=1, num_videos=1)
    assert [x["world"] for x in replayed.runs[0]["executions"]] == [x["world"] for x in result.runs[0]["executions"]]


def test_replay_executes_the_seed_exactly_without_a_physics_check(tmp_path: Path, registry: Registry) -> None:
    result = run(tmp_path, registry, {"plugin": "replay"}, runs=1, num_videos=1)
    executions = result.runs[0]["executions"]
    assert [x["population_row"] for x in executions] == [0, 0] and result.runs[0]["evaluations"] == 1
    assert result.runs[0]["seed"]["grasp_trials"] == []  # no grasp tried in the twin
    with np.load(tmp_path / "run" / "optimizer" / "run_000.npz") as saved:
        np.testing.assert_array_equal(saved["population"][0], 0.0)  # the zero change: the seed
        seed_path, seed_gripper = saved["seed_path"], saved["seed_gripper"]
    trajectory = read_trajectory(tmp_path / "run" / "optimizer" / "run_000_exec_0")
    np.testing.assert_array_equal(trajectory.gripper_commands, seed_gripper)
    np.testing.assert_allclose(trajectory.tcp_poses_W[:, :3], seed_path[:, :3], atol=1e-12)


def test_a_searching_method_checks_the_grasp_in_the_twin(cem_run) -> None:
    _, result = cem_run
    trials = result.runs[0]["seed"]["grasp_trials"]
    assert trials and trials[0]["object"] == "block" and trials[0]["grasp_rank"] == 0
    assert len(trials) <= 4 and all(not t["held"] for t in trials[:-1])  # the trials stop at the first grasp held


def test_pictures_and_the_best_rollout_video_are_written(cem_run) -> None:
    folder, _ = cem_run
    run_dir = folder / "run"
    assert (run_dir / "plots" / "reference.png").stat().st_size > 0 and (run_dir / "plots" / "cost.png").stat().st_size > 0
    meta = read_json(run_dir / "optimizer" / "best_rollout.json")
    assert meta["num_frames"] == 72 and {"run", "execution", "success", "cost"} <= set(meta["provenance"])


def test_resume_recomputes_no_run(cem_run, registry: Registry) -> None:
    folder, first = cem_run
    again = run(folder, registry, CEM, resume=True)
    stages = again.summary["stages"]["optimizer"]
    assert stages["computed"] == 0 and stages["cached"] == 3
    assert again.summary["transfer"] == first.summary["transfer"]


def test_the_three_method_pipelines_differ_only_in_plugin_choices() -> None:
    files = {name: yaml.safe_load((ROOT / "pipelines" / f"{name}.yaml").read_text()) for name in ("retarget", "mimic", "caster")}
    assert {name: data["name"] for name, data in files.items()} == {n: n for n in files}
    rest = [{k: v for k, v in data.items() if k not in ("name", "stages")} for data in files.values()]
    assert rest[0] == rest[1] == rest[2]
    stages = [data["stages"] for data in files.values()]
    assert set(stages[0]) == set(stages[1]) == set(stages[2])
    differing = {key for key in stages[0] if not stages[0][key] == stages[1][key] == stages[2][key]}
    assert differing == {"feature_extractor", "optimizer"}
    assert files["mimic"]["stages"]["optimizer"] == files["caster"]["stages"]["optimizer"]  # the same budget
    assert files["retarget"]["stages"]["optimizer"] == {"plugin": "replay"}


def test_a_twin_built_from_the_picture_is_what_the_later_stages_see_and_the_task_file_judges(tmp_path, registry) -> None:
    stages = {"segmenter": {"plugin": "fake_segmenter"}, "twin_builder": {"plugin": "fake_twin"}}

    def run_with(folder: Path, extra: dict[str, Any]) -> RunResult:
        folder.mkdir()
        path = spec(folder, CEM, runs=1, num_videos=1)
        data = yaml.safe_load(path.read_text())
        data["stages"] = {**extra, **data["stages"]}
        path.write_text(yaml.safe_dump(data))
        return run_pipeline(load_pipeline(path, registry), registry, folder / "run")

    built = run_with(tmp_path / "built", stages)
    true = run_with(tmp_path / "true", {"segmenter": stages["segmenter"]})
    scene = yaml.safe_load((tmp_path / "built" / "run" / "twin_builder" / "scene.yaml").read_text())
    assert sorted(o["name"] for o in scene["objects"]) == ["block", "bowl", "mug"]
    assert {o.shape.type for o in built.task.scene.objects} == {"box"}  # fake_twin builds boxes
    assert built.task.scene.robot == true.task.scene.robot and built.task.scene.cameras[0] == true.task.scene.cameras[0]
    assert true.task.scene.object("bowl").shape.type == "cylinder"
    # the same picture and videos; the evaluation worlds perturb the task file's scene in both
    videos = [(tmp_path / k / "run" / "video_generator" / "seed_000.mp4").read_bytes() for k in ("built", "true")]
    assert videos[0] == videos[1]
    assert [x["world"] for x in built.runs[0]["executions"]] == [x["world"] for x in true.runs[0]["executions"]]
