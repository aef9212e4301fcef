"""`caster policy train` and `caster policy bench` end to end: the fake policy learned from one
recorded mug tree demonstration, benched closed loop in the twin."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caster_core.cli.main import main

pytest.importorskip("mujoco")
pytest.importorskip("caster_tasks")

FAKES = "caster_core.testing.fakes.policy:FAKE_POLICY"
SPARSE = ["--control-every", "96"]


@pytest.fixture(scope="module")
def policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("policy")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("CASTER_PLUGINS", FAKES)
        assert main(["demos", "record", "mug_tree", "--seeds", "2", "--out", str(root / "demos"), "--stride", "16"]) == 0
        assert main(["policy", "train", str(root / "demos"), "--out", str(root / "policy"), "--policy", "fake_policy",
                     "--set", "horizon=12"]) == 0
    return root / "policy"


def test_train_writes_the_policy_and_its_record(policy: Path) -> None:
    record = json.loads((policy / "policy.json").read_text())
    assert record["plugin"] == {"name": "fake_policy", "config": {"horizon": 12}}
    assert record["domains"] == ["mug_tree"] and record["demo_seeds"] == [2]
    assert (policy / "policy.bin").is_file()


def test_bench_runs_closed_loop_counts_and_resumes(policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    out = tmp_path / "bench"
    args = ["policy", "bench", str(policy), "--variants", "sc", "--seeds", "10-11", "--out", str(out), "--videos", "0", *SPARSE]
    assert main(args) == 0
    counts = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert counts["sc"]["successes"] == 0 and counts["sc"]["trials"] == 2
    result = json.loads((out / "sc" / "seed_0010" / "result.json").read_text())
    assert result["goal"] == "hang(mug_short, ?) & hang(mug_tall, ?)"
    assert [p["atom"] for p in result["parts"]] == ["hang(mug_short, ?)", "hang(mug_tall, ?)"]
    assert 1 <= result["cost"]["control_steps"] <= 9 and result["cost"]["render_s"] > 0
    assert not (out / "sc" / "seed_0010" / "rollout.mp4").exists()  # --videos 0 (tests/test_closed_loop.py writes one)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "fake_policy" and summary["variants"]["sc"]["plan_s_mean"] is None
    assert "| fake_policy |" in (out / "table.md").read_text()
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    assert "kept" in capsys.readouterr().err


def test_bench_takes_one_goal_for_every_trial(policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    out = tmp_path / "one_mug"
    assert main(["policy", "bench", str(policy), "--variants", "sc", "--seeds", "10", "--out", str(out), "--videos", "0",
                 "--goal", "hang(mug_short, ?)", *SPARSE]) == 0
    result = json.loads((out / "sc" / "seed_0010" / "result.json").read_text())
    assert result["goal"] == "hang(mug_short, ?)" and [p["atom"] for p in result["parts"]] == ["hang(mug_short, ?)"]
    assert json.loads((out / "bench.json").read_text())["goal"] == "hang(mug_short, ?)"


def test_bench_refuses_the_layouts_it_was_trained_on(policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CASTER_PLUGINS", FAKES)
    assert main(["policy", "bench", str(policy), "--seeds", "1-3", "--out", str(tmp_path / "b"), *SPARSE]) == 2
    assert "seeds [2]" in capsys.readouterr().err
    assert main(["policy", "bench", str(tmp_path), "--out", str(tmp_path / "c")]) == 2
    assert "no policy.json" in capsys.readouterr().err
