"""`caster skills train` and `caster skills evaluate` end to end on one recorded mug tree
demonstration, with the numpy fakes as sampler and effect model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caster_core.cli.main import main
from tests.cli.conftest import SKILL_FAKES, LearnedSkills

pytest.importorskip("mujoco")
pytest.importorskip("caster_tasks")

FAKES = SKILL_FAKES


def test_train_then_evaluate(mug_tree_skills: LearnedSkills, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    skills, summary = mug_tree_skills.skills, mug_tree_skills.train_summary  # recorded and trained in conftest.py
    assert summary["skills"] == {"pick[mug_short]": 1, "place[mug_short,peg_low_1]": 1}
    record = json.loads((skills / "skills.json").read_text())
    assert 0.0 <= record["segmentation"]["mIoU"] <= 1.0 and record["effect_labels"]["entities"] == 2
    # the place skill ends a quarter second after the arm stopped, not at the demonstration's end
    assert record["skills"]["place[mug_short,peg_low_1]"]["mean_duration_s"] < 10.0
    # one demonstration agrees with itself: the pick started at the robot's home TCP
    start = record["skills"]["pick[mug_short]"]["start_W"]
    assert start is not None and abs(start[2] - 0.487) < 0.01
    assert (skills / "sampler.bin").is_file() and (skills / "effects.bin").is_file()
    out = tmp_path / "evaluation"
    assert main(["skills", "evaluate", str(skills), "--seeds", "10", "--out", str(out), "--samples", "4", "--videos", "1"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["layouts"] == 1 and result["seeds"] == [10]
    saved = json.loads((out / "results.json").read_text())["results"][0]
    assert [s["skill"] for s in saved["skills"]] in (["pick[mug_short]", "place[mug_short,peg_low_1]"], ["pick[mug_short]"], [])
    # a chain that reached the twin was judged there and filmed; one that did not says why
    assert (out / "seed_0010.mp4").is_file() == ("effect_errors" in saved)
    assert saved["reason"]


def test_train_names_a_folder_without_demonstrations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["skills", "train", str(tmp_path), "--out", str(tmp_path / "skills")]) == 2
    assert "no demonstrations" in capsys.readouterr().err
