"""`caster tasks show` on a task file as on an installed task's name."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from caster_core.cli.main import main
from caster_core.testing.fixtures import tiny_task


def test_show_reads_a_task_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "my_task.yaml"
    path.write_text(yaml.safe_dump(tiny_task().model_dump(mode="json"), sort_keys=False))
    assert main(["tasks", "show", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"# task 'tiny_block_in_bowl' from file {path}\n")
    task_text, summary_text = out.split("# summary")
    assert yaml.safe_load(task_text)["name"] == "tiny_block_in_bowl"
    assert yaml.safe_load(summary_text)["roles"] == {"targets": ["block"], "context": ["bowl"], "irrelevant": ["mug"]}


def test_show_names_a_missing_or_invalid_task_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tasks", "show", str(tmp_path / "absent.yaml")]) == 2
    assert "file not found" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nprompt: 3\n")
    assert main(["tasks", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(bad) in err
