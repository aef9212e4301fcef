"""`caster stack plan` and `caster stack bench` end to end on skills learned (by the numpy
fakes) from one recorded mug tree demonstration, with the fake transit planner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caster_core.cli.main import main
from tests.cli.conftest import SKILL_FAKES, LearnedSkills

pytest.importorskip("mujoco")
pytest.importorskip("caster_tasks")
pytest.importorskip("caster_planning")

FAKES = f"{SKILL_FAKES},caster_core.testing.fakes.transit:FAKE_TRANSIT_PLANNER"
SMALL = ["--transit", "fake_transit_planner", "--planner-set", "samples_per_skill=2", "--planner-set", "max_expansions=6"]


@pytest.fixture(scope="module")
def skills(mug_tree_skills: LearnedSkills) -> Path:
    """The skills of ``caster skills train`` on one recorded demonstration (tests/cli/conftest.py)."""
    return mug_tree_skills.skills


def test_plan_writes_the_plan_the_tree_and_the_verdict(skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    capsys.readouterr()
    out = tmp_path / "plan"
    assert main(["stack", "plan", str(skills), "--seed", "10", "--goal", "hang(mug_short, ?)", "--out", str(out), *SMALL]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["goal"] == "hang(mug_short, ?)"
    plan = json.loads((out / "plan.json").read_text())
    assert plan["tree"] and plan["skeletons"][0]["skeleton"] == "pick[mug_short] -> place[mug_short,peg_low_1]"
    assert (out / "tree.png").is_file() and (out / "result.json").is_file()
    assert (out / "rollout.mp4").is_file() == summary["found"]


def test_bench_counts_resumes_and_refuses_other_options(skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    out = tmp_path / "bench"
    args = ["stack", "bench", str(skills), "--variants", "sc", "--seeds", "10-11", "--out", str(out), "--videos", "0", *SMALL]
    assert main(args) == 0
    counts = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # the trial goal hangs both mugs; one demonstration taught nothing for the tall one
    assert counts["sc"]["successes"] == 0 and counts["sc"]["trials"] == 2
    assert "| stack |" in (out / "table.md").read_text()
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    assert "kept" in capsys.readouterr().err
    assert main([*args[:-len(SMALL)], "--resume", "--transit", "fake_transit_planner"]) == 2
    assert "other settings" in capsys.readouterr().err


def test_bench_will_not_write_into_a_folder_of_something_else(skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["stack", "bench", str(skills), "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_replan_runs_the_same_first_plan_round_by_round(skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    # layout 2, the demonstration's own: the fake sampler replays what it was shown
    args = ["stack", "plan", str(skills), "--seed", "2", "--goal", "hang(mug_short, ?)", *SMALL]
    assert main([*args, "--out", str(tmp_path / "open")]) == 0
    assert main([*args, "--out", str(tmp_path / "replan"), "--replan", "hand_empty"]) == 0
    capsys.readouterr()
    open_loop = json.loads((tmp_path / "open" / "plan.json").read_text())
    first = json.loads((tmp_path / "replan" / "rounds" / "round_0" / "plan.json").read_text())
    # the first round sees the scene the open-loop plan saw, so it plans the same
    assert first["skeleton"] == open_loop["skeleton"] and first["steps"] == open_loop["steps"]
    result = json.loads((tmp_path / "replan" / "result.json").read_text())
    assert result["replanned"] and (tmp_path / "replan" / "rollout.mp4").is_file()
    assert open_loop["found"]
    # one round: the pick and the place that lets go; then no atom is left
    assert [r["ran"] for r in result["rounds"]] == [[s["call"] for s in open_loop["steps"]]] == [["pick[mug_short]", "place[mug_short,peg_low_1]"]]
    # an error per predicted motion: the place's (the demonstrated pick left its mug still, so none is predicted for it)
    assert result["duration_s"] > 0 and [e["skill"] for e in result["effect_errors"]] == ["place[mug_short,peg_low_1]"]
    assert result["success"] == json.loads((tmp_path / "open" / "result.json").read_text())["success"] is True


def test_replan_after_every_skill_plans_the_rest_of_the_skeleton(skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    args = ["stack", "plan", str(skills), "--seed", "2", "--goal", "hang(mug_short, ?)", *SMALL]
    assert main([*args, "--out", str(tmp_path / "skill"), "--replan", "skill"]) == 0
    result = json.loads((tmp_path / "skill" / "result.json").read_text())
    assert [r["ran"] for r in result["rounds"]] == [["pick[mug_short]"], ["place[mug_short,peg_low_1]"]]
    second = json.loads((tmp_path / "skill" / "rounds" / "round_1" / "plan.json").read_text())
    assert [s["skeleton"] for s in second["skeletons"]] == ["place[mug_short,peg_low_1]"]  # the rest of the first plan, no other
    assert main([*args, "--out", str(tmp_path / "bad"), "--replan", "sometimes"]) == 2
    assert "not one of off, hand_empty, skill" in capsys.readouterr().err
