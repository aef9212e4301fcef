"""`caster bench` end to end on the tiny task: three method files that differ only in plugin
choices (fakes of caster_core.testing for videos, tracks and features; the real ``mujoco``
twin and the real ``cem`` / ``replay`` optimizers through the registry), 72 frames at 24 fps
and tiny budgets, so the whole file stays short."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from structlog.testing import capture_logs

from caster_core.bench import BenchResult, ProfileStudy, method_overrides, run_bench, write_profiles
from caster_core.cli.main import main
from caster_core.errors import BadInputError, CasterError
from caster_core.pipeline.rundir import file_hash, read_json
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fixtures import tiny_pipeline_spec

METHODS = ("retarget", "mimic", "caster")
TASK = "tiny_block_in_bowl"
COPIED = ("video_generator", "validator", "tracker")


@pytest.fixture(scope="module")
def registry(twin_registry: Registry) -> Registry:
    return twin_registry


def method_spec(name: str) -> dict[str, Any]:
    optimizer = {"plugin": "replay"} if name == "retarget" else None
    return tiny_pipeline_spec(name, optimizer, task="banana_in_pan")


def write_pipelines(folder: Path, **changes: dict[str, Any]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name in METHODS:
        data = method_spec(name)
        data["stages"].update(changes.get(name, {}))
        (folder / f"{name}.yaml").write_text(yaml.safe_dump(data))
    return folder


LOGS: list[dict[str, Any]] = []


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory, registry: Registry) -> BenchResult:
    root = tmp_path_factory.mktemp("bench")
    pipelines = write_pipelines(root / "pipelines")
    with capture_logs() as logs:
        result = run_bench(METHODS, [TASK], root / "out", registry=registry, pipelines_dir=pipelines)
    LOGS[:] = logs
    return result


def test_results_files_agree_with_the_run_directories(bench: BenchResult) -> None:
    out = bench.out
    assert [p.name for p in bench.files] == ["results.json", "results.csv", "results.md", "results.png"]
    assert all(p.stat().st_size > 0 for p in bench.files)
    results = read_json(out / "results.json")
    assert results["methods"] == list(METHODS) and results["tasks"] == [TASK]
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [(r["task"], r["method"]) for r in rows] == [(TASK, m) for m in METHODS]
    table = (out / "results.md").read_text()
    for method, row in zip(METHODS, rows, strict=True):
        run_dir = out / TASK / method
        scores = [read_json(run_dir / "optimizer" / f"run_{r:03d}.json")["success_rate"] for r in (0, 1)]
        cell = results["results"][TASK][method]
        assert cell["run_scores"] == scores and cell["mean"] == pytest.approx(np.mean(scores))
        assert cell["mean"] == read_json(run_dir / "summary.json")["transfer"]["mean"]
        assert float(row["mean"]) == pytest.approx(cell["mean"]) and cell["status"] == "finished"
        assert cell["videos"] == 2 and cell["duration_s"] > 0
        overall = results["overall"][method]
        assert overall["mean"] == pytest.approx(np.mean(scores)) and overall["mean_of_task_means"] == pytest.approx(cell["mean"])
        assert f"{100 * cell['mean']:.1f} ± {100 * cell['standard_error']:.1f}" in table
        failures = read_json(run_dir / "summary.json")["transfer"]["failures"]
        assert cell["failures"] == failures and failures["success"] == sum(
            x["success"] for r in (0, 1) for x in read_json(run_dir / "optimizer" / f"run_{r:03d}.json")["executions"])
    assert table.splitlines()[4] == "| task | retarget | mimic | caster |"
    assert "Executions by the stage they failed at" in table
    assert any(line.startswith("| overall |") for line in table.splitlines())
    total_min = sum(results["results"][TASK][m]["duration_s"] for m in METHODS) / 60
    assert f"Run time: {total_min:.1f} min in all." in table
    [piece] = results["pieces"]
    assert piece["jobs"] == 1 and piece["runs"] == 3 and 0 < piece["wall_s"] == results["wall_s"]
    assert f"Wall clock: {piece['wall_s'] / 60:.1f} min, the sum of the invocations" in table
    stage_s = {m: results["results"][TASK][m]["stage_s"] for m in METHODS}
    assert stage_s["retarget"]["video_generator"] > 0 and stage_s["caster"]["optimizer"] > 0
    assert stage_s["caster"] == {k: v["duration_s"] for k, v in read_json(out / TASK / "caster" / "summary.json")["stages"].items()}
    time_section = table[table.index("Run time: "):].splitlines()
    assert sum(line.startswith(f"| {TASK} |") or line.startswith("| all |") for line in time_section) == 2
    for method in METHODS:  # executions by failure stage, per task
        failures = results["results"][TASK][method]["failures"]
        assert any(line.startswith(f"| {TASK} | {method} | {failures['success']} |") for line in table.splitlines())


def test_a_task_runs_in_a_worker_process_with_the_same_result(
        bench: BenchResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """jobs > 1 runs the task in a worker process of the local executor; the seeded cem gives
    there what it gave in this process (two tasks at once: the slow test below)."""
    # the worker finds the fakes as any process would: through CASTER_PLUGINS
    monkeypatch.setenv("CASTER_PLUGINS", "caster_core.testing.fakes:fake_specs")
    registry = Registry.discover()
    pipelines = write_pipelines(tmp_path / "pipelines")
    worker = run_bench(["caster"], [TASK], tmp_path / "out", registry=registry, pipelines_dir=pipelines, jobs=2)
    alone, there = bench.cell(TASK, "caster"), worker.cell(TASK, "caster")
    assert there.status == "finished" and there.summary == alone.summary and there.failures == alone.failures
    assert [p["jobs"] for p in read_json(tmp_path / "out" / "results.json")["pieces"]] == [2]
    with pytest.raises(BadInputError, match="--jobs -1"):
        run_bench(METHODS, [TASK], tmp_path / "other", registry=registry, pipelines_dir=pipelines, jobs=-1)


@pytest.mark.slow  # two tasks of three methods in two worker processes: about half a minute on 2 cores
def test_jobs_run_tasks_in_worker_processes_with_the_same_results(
        bench: BenchResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the workers find the fakes as any process would: through CASTER_PLUGINS
    monkeypatch.setenv("CASTER_PLUGINS", "caster_core.testing.fakes:fake_specs")
    registry = Registry.discover()
    pipelines = write_pipelines(tmp_path / "pipelines")
    parallel = run_bench(METHODS, [TASK, "plate_orange"], tmp_path / "out", registry=registry, pipelines_dir=pipelines, jobs=2)
    for method in METHODS:
        alone, together = bench.cell(TASK, method), parallel.cell(TASK, method)
        assert together.status == "finished" and together.summary == alone.summary and together.failures == alone.failures
        assert parallel.cell("plate_orange", method).status == "finished"
    results = read_json(tmp_path / "out" / "results.json")
    assert [p["jobs"] for p in results["pieces"]] == [2] and results["tasks"] == [TASK, "plate_orange"]
    with pytest.raises(BadInputError, match="--jobs -1"):
        run_bench(METHODS, [TASK], tmp_path / "other", registry=registry, pipelines_dir=pipelines, jobs=-1)


def test_every_method_sees_the_same_videos(bench: BenchResult) -> None:
    out = bench.out / TASK
    hashes = {m: sorted(file_hash(p) for p in (out / m / "video_generator").glob("*.mp4")) for m in METHODS}
    assert len(hashes["retarget"]) == 2 and hashes["mimic"] == hashes["retarget"] == hashes["caster"]
    assert read_json(out / "retarget" / "summary.json")["stages"]["video_generator"]["computed"] == 2
    for method in METHODS[1:]:
        stages = read_json(out / method / "summary.json")["stages"]
        assert all(stages[s]["computed"] == 0 and stages[s]["cached"] > 0 for s in COPIED), stages
        assert stages["optimizer"]["computed"] == 2  # the method's own work
        assert bench.cell(TASK, method).shared_from == "retarget"


def test_progress_is_one_line_per_method_start_and_finish(bench: BenchResult) -> None:
    events = [(e["event"], e.get("method")) for e in LOGS if e["event"].startswith("bench run")]
    assert events == [(e, m) for m in METHODS for e in ("bench run started", "bench run finished")]
    finished = [e for e in LOGS if e["event"] == "bench run finished"]
    assert all("success" in e and e["duration_s"] > 0 for e in finished)


def test_resume_reads_back_finished_runs(bench: BenchResult, registry: Registry) -> None:
    pipelines = bench.out.parent / "pipelines"
    before = {m: (bench.out / TASK / m / "summary.json").stat().st_mtime_ns for m in METHODS}
    again = run_bench(METHODS, [TASK], bench.out, resume=True, registry=registry, pipelines_dir=pipelines)
    assert {m: (bench.out / TASK / m / "summary.json").stat().st_mtime_ns for m in METHODS} == before
    assert all(again.cell(TASK, m).status == "read back" for m in METHODS)
    assert again.to_dict()["overall"] == bench.to_dict()["overall"]
    assert again.pieces == bench.pieces  # reading back adds no piece to the bench's wall clock
    with pytest.raises(BadInputError, match="already holds a run"):
        run_bench(METHODS, [TASK], bench.out, registry=registry, pipelines_dir=pipelines)


def test_an_interrupted_method_is_continued(tmp_path: Path, registry: Registry) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines")
    out = tmp_path / "out"
    run_bench(["retarget"], [TASK], out, registry=registry, pipelines_dir=pipelines)
    (out / TASK / "retarget" / "summary.json").unlink()  # as if stopped before the end
    again = run_bench(["retarget"], [TASK], out, resume=True, registry=registry, pipelines_dir=pipelines)
    stages = read_json(out / TASK / "retarget" / "summary.json")["stages"]
    assert again.cell(TASK, "retarget").status == "finished"
    assert all(stats["computed"] == 0 for stats in stages.values()), stages
    # the bench's wall clock is the sum of its pieces, each recorded in results.json
    first, second = read_json(out / "results.json")["pieces"]
    assert again.wall_s == pytest.approx(first["wall_s"] + second["wall_s"])


def test_methods_that_would_not_share_videos_are_refused(tmp_path: Path, registry: Registry) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines", mimic={"video_generator": {"plugin": "fake_video", "square_px": 3}})
    with pytest.raises(BadInputError, match="stages.video_generator"):
        run_bench(METHODS, [TASK], tmp_path / "out", registry=registry, pipelines_dir=pipelines)
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_methods_on_other_video_seeds_are_refused(tmp_path: Path, registry: Registry) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines")
    data = yaml.safe_load((pipelines / "caster.yaml").read_text())
    (pipelines / "caster.yaml").write_text(yaml.safe_dump({**data, "first_video_seed": 100}))
    with pytest.raises(BadInputError, match="first_video_seed"):
        run_bench(METHODS, [TASK], tmp_path / "out", registry=registry, pipelines_dir=pipelines)


def test_a_failed_stage_counts_as_runs_without_trajectory(tmp_path: Path, registry: Registry) -> None:
    no_video_passes = {"validator": {"plugin": "fake_validator", "square_rgb": [1, 2, 3], "tolerance": 0}}
    pipelines = write_pipelines(tmp_path / "pipelines", retarget=no_video_passes)
    result = run_bench(["retarget"], [TASK], tmp_path / "out", registry=registry, pipelines_dir=pipelines)
    cell = result.cell(TASK, "retarget")
    assert cell.status == "failed" and "no video passed validation" in (cell.error or "")
    assert cell.summary.run_scores == (0.0, 0.0) and cell.summary.num_without_trajectory == 2
    assert cell.valid_videos == 0 and cell.videos == 2 and cell.failures == {"no_trajectory": 2}
    assert "(failed)" in (tmp_path / "out" / "results.md").read_text()


def test_quick_settings_apply_only_where_the_optimizer_has_them(tmp_path: Path, registry: Registry) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines")
    quick = ["num_videos=8", "transfer.runs=3", "transfer.executions=1"]
    assert method_overrides(pipelines / "caster.yaml", TASK, registry, quick=True) == [f"task={TASK}", *quick, "stages.optimizer.iterations=3"]
    assert method_overrides(pipelines / "retarget.yaml", TASK, registry, quick=True) == [f"task={TASK}", *quick]
    with pytest.raises(BadInputError, match="no profile setting"):
        method_overrides(pipelines / "caster.yaml", TASK, registry, profile="poor")


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["bench", *args], registry_factory=lambda: Registry.discover().merged(Registry.from_specs(fake_specs())))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("args, fragment", [
    (["--methods", "retarget,mimc"], "unknown method 'mimc'"),
    (["--tasks", "tiny_block_in_bowel"], "unknown task 'tiny_block_in_bowel'"),
    (["--profile", "poor"], "no profile setting"),
    (["--profile", "a", "--profiles", "a,b"], "exclude each other"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], fragment: str) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines")
    code, _, err = cli(capsys, "--tasks", TASK, *args, "--pipelines", str(pipelines), "--out", str(tmp_path / "out"))
    assert code == 2, err
    assert fragment in err and "hint:" in err and "Traceback" not in err
    if "mimc" in args[-1]:
        assert "did you mean 'mimic'" in err


def test_missing_pipelines_folder_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(capsys, "--tasks", TASK)
    assert code == 2 and "no pipelines folder" in err and "--pipelines DIR" in err


def test_cli_prints_the_table(bench: BenchResult, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = cli(capsys, "--tasks", TASK, "--resume", "--out", str(bench.out), "--pipelines", str(bench.out.parent / "pipelines"))
    assert code == 0, err
    assert "| task | retarget | mimic | caster |" in out and "results.json" in out
    assert json.loads((bench.out / "results.json").read_text())["results"][TASK]["caster"]["status"] == "read back"


def test_a_copied_stage_that_is_recomputed_is_an_error(bench: BenchResult, tmp_path: Path, registry: Registry) -> None:
    pipelines, out = bench.out.parent / "pipelines", tmp_path / "out"
    shutil.copytree(bench.out / TASK / "retarget", out / TASK / "retarget")  # a finished retarget run of these pipelines
    record = out / TASK / "retarget" / "tracker" / "seed_000.record.json"
    record.write_text(record.read_text().replace('"key": "', '"key": "0'))  # a stale cache key
    with pytest.raises(CasterError, match="instead of reusing"):
        run_bench(["retarget", "mimic"], [TASK], out, resume=True, registry=registry, pipelines_dir=pipelines)


def test_profile_override_needs_a_generator_with_profiles(tmp_path: Path, registry: Registry) -> None:
    if "scripted" not in registry.names("video_generator"):
        pytest.skip("needs the video generator 'scripted'")
    path = tmp_path / "scripted.yaml"
    data = method_spec("caster")
    data["stages"]["video_generator"] = {"plugin": "scripted", "profile": "typical"}
    path.write_text(yaml.safe_dump(data))
    assert method_overrides(path, TASK, registry, profile="poor") == [f"task={TASK}", "stages.video_generator.profile=poor"]


def test_the_profile_table_counts_valid_videos_and_method_success(bench: BenchResult, tmp_path: Path) -> None:
    study = ProfileStudy(tmp_path, ("a", "b"), {"a": bench, "b": bench})
    files = write_profiles(study)
    assert [f.name for f in files] == ["profiles.json", "profiles.csv", "profiles.md"]
    data = read_json(tmp_path / "profiles.json")
    valid = bench.cell(TASK, "retarget").valid_videos
    assert data["table"]["a"]["valid_videos"] == valid and data["table"]["a"]["total_videos"] == 2
    assert data["table"]["b"]["methods"]["caster"]["mean"] == bench.overall["caster"].mean
    rows = list(csv.DictReader((tmp_path / "profiles.csv").open()))
    assert [r["profile"] for r in rows] == ["a", "b"] and float(rows[0]["mimic_mean"]) == pytest.approx(bench.overall["mimic"].mean)
    assert f"| a | {valid}/2 |" in (tmp_path / "profiles.md").read_text()
