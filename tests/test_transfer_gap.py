"""Sim-to-sim evaluation of a bench folder: trajectories re-executed in another simulator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from caster_core.errors import BadInputError
from caster_core.evaluation import EvaluationWorldSettings, draw_perturbation
from caster_core.pipeline.transfer import evaluation_world_seed
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fixtures import tiny_task
from caster_core.trajectoryfile import RobotTrajectory, write_trajectory
from caster_core.transfer_gap import transfer_gap

FPS = 24.0


def _bench(root: Path, recorded_success: bool) -> Path:
    """A bench folder with one task and one method: run 0 executed once (recorded as
    ``recorded_success``, the trajectory holds the fake twin's tool still, which fails the
    task), run 1 produced no trajectory."""
    task = tiny_task()
    run_dir = root / task.name / "caster"
    (run_dir / "optimizer").mkdir(parents=True)
    settings = EvaluationWorldSettings()
    (run_dir / "spec.yaml").write_text(yaml.safe_dump({"seed": 3, "transfer": {"evaluation_world": settings.model_dump(mode="json")}}))
    (run_dir / "task.yaml").write_text(yaml.safe_dump(task.model_dump(mode="json")))
    world = draw_perturbation(task.scene, evaluation_world_seed(3, 0, 0), settings).to_dict()
    record = {"run": 0, "status": "executed", "executions": [{"execution": 0, "success": recorded_success, "reason": "", "world": world}]}
    (run_dir / "optimizer" / "run_000.json").write_text(json.dumps(record))
    (run_dir / "optimizer" / "run_001.json").write_text(json.dumps({"run": 1, "status": "failed", "reason": "no video"}))
    T = 24
    tool = np.tile([0.3, 0.0, 0.4], (T, 1))
    write_trajectory(run_dir / "optimizer" / "run_000_exec_0", RobotTrajectory(
        times_s=np.arange(T) / FPS, joint_positions=tool, gripper_commands=np.zeros(T),
        tcp_poses_W=np.concatenate([tool, np.tile([1.0, 0.0, 0.0, 0.0], (T, 1))], axis=1),
        joint_names=("x", "y", "z"), robot="panda", fps=FPS))
    return root


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.discover().merged(Registry.from_specs(fake_specs()))


def test_the_gap_is_the_recorded_score_minus_the_other_engines(tmp_path: Path, registry: Registry) -> None:
    bench = _bench(tmp_path, recorded_success=True)
    result = transfer_gap(bench, "fake_simulator", registry)
    gap = result.tasks["tiny_block_in_bowl"]["caster"]
    assert gap.same_engine.run_scores == (1.0, 0.0)
    assert gap.other_engine.run_scores == (0.0, 0.0)  # holding the tool still does not put the block in the bowl
    assert gap.gap == pytest.approx(0.5)
    assert result.overall["caster"].gap == pytest.approx(0.5)
    saved = json.loads((bench / "transfer_fake_simulator.json").read_text())
    assert saved["overall"]["caster"]["gap"] == pytest.approx(0.5)
    assert "| tiny_block_in_bowl | 50 ± 50 / 0 ± 0 (+50) |" in (bench / "transfer_fake_simulator.md").read_text()


def test_a_world_that_does_not_redraw_is_an_error(tmp_path: Path, registry: Registry) -> None:
    bench = _bench(tmp_path, recorded_success=False)
    path = bench / "tiny_block_in_bowl" / "caster" / "optimizer" / "run_000.json"
    record = json.loads(path.read_text())
    record["executions"][0]["world"]["table_friction_scale"] = 5.0
    path.write_text(json.dumps(record))
    with pytest.raises(BadInputError, match="does not redraw"):
        transfer_gap(bench, "fake_simulator", registry)


def test_unknown_engine_and_empty_folder_are_clear_errors(tmp_path: Path, registry: Registry) -> None:
    with pytest.raises(BadInputError, match="no simulator plugin named 'bulet'"):
        transfer_gap(tmp_path, "bulet", registry)
    with pytest.raises(BadInputError, match="no bench run folders"):
        transfer_gap(tmp_path, "fake_simulator", registry)
