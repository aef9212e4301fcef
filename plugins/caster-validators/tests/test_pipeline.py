"""``vlm`` as the pipeline's validator stage (fake endpoint on loopback), and from the CLI."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from caster_core.errors import StageError
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.runner import run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs
from caster_validators.specs import VLM
from caster_validators.testing import FakeVLMEndpoint


def write_spec(folder: Path, validator: dict[str, Any]) -> Path:
    spec = {
        "format": 1, "name": "vlm-e2e", "seed": 0, "task": "tiny_block_in_bowl", "num_videos": 2,
        "clock": {"num_frames": 12, "fps": 12},
        "stages": {
            "simulator": {"plugin": "fake_simulator"},
            "video_generator": {"plugin": "fake_video"},
            "validator": {"plugin": "vlm", **validator},
        },
    }
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.fixture
def registry() -> Registry:
    return Registry.from_specs([*fake_specs(), VLM])


def test_pipeline_writes_the_vlm_verdicts(tmp_path: Path, registry: Registry) -> None:
    with FakeVLMEndpoint() as endpoint:
        config = {"base_url": endpoint.base_url, "model": "fake-vlm", "num_frames": 4, "threshold": 0.3}
        result = run_pipeline(load_pipeline(write_spec(tmp_path, config), registry), registry, tmp_path / "run")
        assert endpoint.requests == 2
        # the answers are kept in the run directory: asking again (a validator whose cache
        # record was lost) gets them from there, not from the server
        assert len(list((tmp_path / "run" / "answers").glob("*.json"))) == 2
        for seed in (0, 1):
            (tmp_path / "run" / "validator" / f"seed_{seed:03d}.record.json").unlink()
        again = run_pipeline(load_pipeline(write_spec(tmp_path, config), registry), registry, tmp_path / "run", resume=True)
        assert endpoint.requests == 2 and again.summary["stages"]["validator"]["computed"] == 2
        assert again.verdicts == result.verdicts
    for seed in (0, 1):
        saved = read_json(tmp_path / "run" / "validator" / f"seed_{seed:03d}.json")
        assert saved["score"] == result.verdicts[seed].score and saved["passed"] == (saved["score"] >= 0.3)
        assert saved["reasons"][0].startswith("4 frames")
    assert result.kept == [s for s, v in sorted(result.verdicts.items()) if v.passed]


def test_unreachable_endpoint_is_a_stage_error_naming_base_url(tmp_path: Path, registry: Registry) -> None:
    with socket.socket() as bound:  # bound, not listening: connections are refused
        bound.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{bound.getsockname()[1]}/v1"
        config = {"base_url": url, "model": "m", "retries": 1, "retry_delay_s": 0.01}
        with pytest.raises(StageError) as info:
            run_pipeline(load_pipeline(write_spec(tmp_path, config), registry), registry, tmp_path / "run")
    assert info.value.stage == "validator" and "Connection refused" in info.value.message
    assert url in info.value.hint and "base_url" in info.value.hint


def test_caster_plugins_check_vlm_passes() -> None:
    code = "import sys; from caster_core.cli.main import main; sys.exit(main())"
    done = subprocess.run([sys.executable, "-c", code, "plugins", "check", "vlm"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "validator.deterministic" in done.stdout and "6 checks passed" in done.stdout
