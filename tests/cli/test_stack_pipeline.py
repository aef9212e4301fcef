"""`caster pipeline run` on a stack spec: demonstrations recorded, skills learned (by the numpy
fakes), trials planned and judged, all in one run directory; the shipped spec validates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from caster_core.cli.main import main

pytest.importorskip("mujoco")
pytest.importorskip("caster_tasks")
pytest.importorskip("caster_planning")

FAKES = ("caster_core.testing.fakes.skills:FAKE_SKILL_SAMPLER,caster_core.testing.fakes.skills:FAKE_EFFECT_MODEL,"
         "caster_core.testing.fakes.transit:FAKE_TRANSIT_PLANNER")
SHIPPED = Path(__file__).resolve().parents[2] / "pipelines" / "stack-mugtree.yaml"


def _spec(tmp_path: Path) -> Path:
    data = yaml.safe_load(SHIPPED.read_text())
    data["demos"] = {"seeds": [2], "stride": 8}
    data["skills"].update(sampler={"plugin": "fake_skill_sampler"}, effect_model={"plugin": "fake_effect_model"})
    data["bench"] = {"method": "stack", "variants": ["sc"], "seeds": [10], "videos": 0}
    data["stages"]["transit_planner"] = {"plugin": "fake_transit_planner"}
    data["stages"]["planner"].update(samples_per_skill=2, max_expansions=6)
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_shipped_spec_validates(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["pipeline", "validate", str(SHIPPED)]) == 0
    assert "stack_dfs" in capsys.readouterr().out
    assert main(["pipeline", "validate", str(SHIPPED), "--set", "bench.seeds=0-3"]) == 2
    assert "demonstration seeds" in capsys.readouterr().err
    assert main(["pipeline", "validate", str(SHIPPED), "--set", "stages.planner.use_effect=false"]) == 2
    assert "stages.planner.use_effect" in capsys.readouterr().err


def test_a_stack_run_records_learns_benches_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    spec, out = _spec(tmp_path), tmp_path / "run"
    assert main(["pipeline", "run", str(spec), "--out", str(out)]) == 0
    counts = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert counts["sc"]["trials"] == 1
    assert (out / "demos" / "seed_0002" / "demo.json").is_file() and (out / "skills" / "skills.json").is_file()
    assert (out / "bench" / "sc" / "seed_0010" / "plan.json").is_file() and (out / "bench" / "table.md").is_file()
    assert json.loads((out / "summary.json").read_text())["variants"]["sc"]["trials"] == 1
    assert main(["pipeline", "run", str(spec), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["pipeline", "run", str(spec), "--out", str(out), "--resume"]) == 0
    assert "kept" in capsys.readouterr().err
    assert main(["pipeline", "run", str(spec), "--out", str(out), "--resume", "--set", "bench.method=other"]) == 2
    assert "another spec" in capsys.readouterr().err
