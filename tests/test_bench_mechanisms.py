"""benchmarks/bench_mechanisms.py: runs split by their video's story errors, failures counted."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_mechanisms", ROOT / "benchmarks" / "bench_mechanisms.py")
mechanisms = importlib.util.module_from_spec(spec)
sys.modules["bench_mechanisms"] = mechanisms
spec.loader.exec_module(mechanisms)


def write_run(run_dir: Path, run: int, video: int, outcomes: list[str] | None, errors: dict[str, list[int]]) -> None:
    (run_dir / "optimizer").mkdir(parents=True, exist_ok=True)
    (run_dir / "video_generator").mkdir(parents=True, exist_ok=True)
    record = {"run": run, "video_seed": video}
    if outcomes is None:
        record.update(status="failed", reason="no feasible candidate in the final population", executions=[], success_rate=0.0)
    else:
        record.update(status="executed", executions=[{"failure": f, "success": f == "success"} for f in outcomes],
                      success_rate=sum(f == "success" for f in outcomes) / len(outcomes))
    (run_dir / "optimizer" / f"run_{run:03d}.json").write_text(json.dumps(record))
    (run_dir / "video_generator" / f"seed_{video:03d}.truth.json").write_text(json.dumps({"error_frames": errors}))


def test_runs_are_split_by_the_story_errors_of_their_video(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bench = tmp_path / "bench"
    run_dir = bench / "banana_in_pan" / "mimic"
    write_run(run_dir, 0, 3, ["success", "success", "placed_wrong"], {"path_noise": [1, 2], "teleport": []})
    write_run(run_dir, 1, 5, ["placed_wrong"] * 3, {"wrong_goal": [40, 41], "path_noise": [3]})
    write_run(run_dir, 2, 8, None, {"still_motion:pan": [10]})
    (bench / "results.json").write_text(json.dumps({"tasks": ["banana_in_pan"], "methods": ["mimic"]}))
    assert mechanisms.main(["--bench", str(bench)]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    c = out["tasks"]["banana_in_pan"]["mimic"]
    assert c["failures"] == {"placed_wrong": 4, "success": 2}
    assert c["without_trajectory"] == ["no feasible candidate in the final population"]
    assert (c["clean_runs"], c["gross_runs"]) == (1, 2)  # noise alone is not a story error; an empty label is none
    assert c["clean_success"] == pytest.approx(2 / 3) and c["gross_success"] == 0.0
    assert c["gross_errors"] == {"still_motion:pan": 1, "wrong_goal": 1}


def test_a_folder_without_results_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="results.json is missing"):
        mechanisms.main(["--bench", str(tmp_path)])
