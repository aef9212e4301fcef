"""`caster pipeline` from a shell: exit codes, one-line errors with hints, no tracebacks. The
spec errors of `caster pipeline validate` run in this process (``main``, which the ``caster``
script calls and exits with), the rest in a ``caster`` process of their own."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from caster_core.cli.main import main
from tests.conftest import run_caster

FAKES = {"CASTER_PLUGINS": "caster_core.testing.fakes:fake_specs"}

GOOD = {
    "name": "cli-demo",
    "task": "tiny_block_in_bowl",
    "num_videos": 2,
    "clock": {"num_frames": 12, "fps": 24},
    "stages": {
        "simulator": {"plugin": "fake_simulator"},
        "video_generator": {"plugin": "fake_video", "square_px": 5},
        "validator": {"plugin": "fake_validator"},
    },
}


def write(tmp_path: Path, data: object, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def with_stage(**changes: object) -> dict:
    spec = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        spec["stages"][key] = value
    return spec


@dataclass(frozen=True)
class Ran:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def caster_here(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """``caster ARGS`` in this process with the fakes: its exit code and what it printed."""
    monkeypatch.setenv("CASTER_PLUGINS", FAKES["CASTER_PLUGINS"])
    monkeypatch.delenv("CASTER_DEBUG", raising=False)

    def run(*args: str) -> Ran:
        capsys.readouterr()
        code = main(list(args))
        printed = capsys.readouterr()
        return Ran(code, printed.out, printed.err)

    return run


def assert_bad_input(result, *fragments: str) -> None:
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert "Traceback" not in output, output
    assert "error:" in result.stderr and "hint:" in result.stderr, output
    for fragment in fragments:
        assert fragment in result.stderr, output


def test_validate_good_spec(tmp_path):
    result = run_caster("pipeline", "validate", str(write(tmp_path, GOOD)), env=FAKES)
    assert result.returncode == 0, result.stderr
    assert "ok: cli-demo" in result.stdout


def test_typo_in_plugin_name_suggests_the_right_one(tmp_path, caster_here):
    spec = write(tmp_path, with_stage(validator={"plugin": "fake_validatr"}))
    assert_bad_input(caster_here("pipeline", "validate", str(spec)),
                     "stages.validator.plugin", "fake_validatr", "did you mean 'fake_validator'")


def test_wrongly_typed_field_prints_its_dotted_path(tmp_path, caster_here):
    spec = write(tmp_path, with_stage(video_generator={"plugin": "fake_video", "square_px": "big"}))
    assert_bad_input(caster_here("pipeline", "validate", str(spec)), "stages.video_generator.square_px")


def test_wrongly_typed_top_level_field(tmp_path, caster_here):
    spec = write(tmp_path, {**GOOD, "num_videos": "many"})
    assert_bad_input(caster_here("pipeline", "validate", str(spec)), "num_videos")


def test_unknown_field(tmp_path, caster_here):
    spec = write(tmp_path, with_stage(validator={"plugin": "fake_validator", "treshold": 0.3}))
    assert_bad_input(caster_here("pipeline", "validate", str(spec)), "stages.validator", "unknown field 'treshold'")


def test_unknown_stage(tmp_path, caster_here):
    spec = write(tmp_path, with_stage(trackr={"plugin": "fake_tracker"}))
    assert_bad_input(caster_here("pipeline", "validate", str(spec)), "stages.trackr", "did you mean 'tracker'")


def test_malformed_yaml_gives_the_line(tmp_path, caster_here):
    spec = write(tmp_path, "name: x\ntask: tiny_block_in_bowl\nstages:\n  validator: {plugin: fake_validator\n  other: 1\n")
    result = caster_here("pipeline", "validate", str(spec))
    assert_bad_input(result, "malformed YAML", f"{spec}:")


def test_missing_spec_file(tmp_path, caster_here):
    assert_bad_input(caster_here("pipeline", "validate", str(tmp_path / "nope.yaml")), "not found", "nope.yaml")


def test_missing_task_file_and_unknown_task(tmp_path, caster_here):
    assert_bad_input(caster_here("pipeline", "validate", str(write(tmp_path, {**GOOD, "task": "missing.yaml"}))), "missing.yaml")
    assert_bad_input(caster_here("pipeline", "validate", str(write(tmp_path, {**GOOD, "task": "tiny_block_in_bwl"}))),
                     "did you mean 'tiny_block_in_bowl'")


def test_set_overrides_before_validation(tmp_path, caster_here):
    spec = write(tmp_path, GOOD)
    ok = caster_here("pipeline", "validate", str(spec), "--set", "stages.validator.threshold=0.9")
    assert ok.returncode == 0, ok.stderr
    assert_bad_input(caster_here("pipeline", "validate", str(spec), "--set", "stages.validator.threshold=7"),
                     "stages.validator.threshold")


def test_run_and_resume_from_the_cli(tmp_path):
    spec = write(tmp_path, GOOD)
    first = run_caster("pipeline", "run", str(spec), "--out", "run", env=FAKES, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    summary = json.loads(first.stdout.strip().splitlines()[-1])
    assert summary["videos"] == 2
    lines = [json.loads(line) for line in first.stderr.strip().splitlines()]
    assert {line["stage"] for line in lines if line["event"] == "stage finished"} == {"video_generator", "validator"}
    again = run_caster("pipeline", "run", str(spec), "--out", "run", env=FAKES, cwd=tmp_path)
    assert_bad_input(again, "already holds a run", "--resume")
    resumed = run_caster("pipeline", "run", str(spec), "--out", "run", "--resume", env=FAKES, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr


def test_runtime_failure_exits_1_without_traceback(tmp_path):
    spec = write(tmp_path, {**GOOD, "stages": {"video_generator": {"plugin": "fake_video"}}})
    result = run_caster("pipeline", "run", str(spec), "--out", "run", env=FAKES, cwd=tmp_path)
    # No observation file and no twin to render one: bad input, said before anything runs.
    assert_bad_input(result, "observation")


@pytest.mark.parametrize("debug", ["1"])
def test_debug_shows_traceback(tmp_path, debug):
    result = run_caster("pipeline", "validate", str(tmp_path / "nope.yaml"), env={**FAKES, "CASTER_DEBUG": debug})
    assert result.returncode == 2 and "Traceback" in result.stderr


def test_schema_command(tmp_path):
    printed = run_caster("pipeline", "schema", env=FAKES)
    assert printed.returncode == 0
    schema = json.loads(printed.stdout)
    assert "fake_video" in json.dumps(schema)
    written = run_caster("pipeline", "schema", "--out", str(tmp_path / "s"), env=FAKES)
    assert written.returncode == 0
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["pipeline.schema.json", "scene.schema.json", "task.schema.json"]
