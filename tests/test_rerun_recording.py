"""`caster pipeline run --rerun FILE.rrd` on the tiny task (fakes of caster_core.testing for
videos, tracks and features; the real ``mujoco`` twin and ``cem``), read back with rerun's
``RrdReader``: the entity paths, their frames on the video clock, the replayed rollouts, and
the errors that stop a run before it starts."""

from __future__ import annotations

import sys
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from caster_core.cli.main import main
from caster_core.pipeline.rundir import TEMP_PREFIX, read_json
from caster_core.registry import Registry
from caster_core.testing.fixtures import tiny_pipeline_spec

FRAMES, FPS = 72, 24.0
SPEC = tiny_pipeline_spec("rerun", validator=False)
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


@dataclass(frozen=True)
class Read:
    """What a recording holds: frames per timed entity, the static entities, and the chunks."""

    frames: Counter[str]
    static: set[str]
    chunks: list[object]

    def column(self, entity: str, component: str) -> list[object]:
        """The values of a timed entity's column, durations as integer nanoseconds."""
        values: list[object] = []
        for chunk in self.chunks:
            if chunk.entity_path == entity and not chunk.is_static:
                column = chunk.to_record_batch().column(component)
                values += (column.cast("int64") if str(column.type).startswith("duration") else column).to_pylist()
        return values


def read(path: Path) -> Read:
    import rerun as rr

    frames: Counter[str] = Counter()
    static: set[str] = set()
    chunks = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a file without its footer warns
        for chunk in rr.chunk.RrdReader(path).stream():
            chunks.append(chunk)
            if chunk.is_static:
                static.add(chunk.entity_path)
            else:
                frames[chunk.entity_path] += chunk.num_rows
    return Read(frames, static, chunks)


def caster(registry: Registry, capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(args), registry_factory=lambda: registry)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def ran(tmp_path_factory: pytest.TempPathFactory, twin_registry: Registry) -> tuple[Path, Path, str]:
    pytest.importorskip("rerun", reason="needs rerun-sdk: pip install 'caster-core[rerun]'")
    folder = tmp_path_factory.mktemp("rerun")
    spec = folder / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MUJOCO_GL", "egl")
        code = main(["pipeline", "run", str(spec), "--out", str(folder / "run"), "--rerun", str(folder / "run.rrd")],
                    registry_factory=lambda: twin_registry)
    assert code == 0
    return folder / "run", folder / "run.rrd", str(spec)


def expected_entities(run_dir: Path) -> set[str]:
    with np.load(run_dir / "tracker" / "seed_000.npz") as data:
        tracked = sorted({key.split("/")[0] for key in data.files})
    layout = read_json(run_dir / "feature_extractor" / "reference.json")["metadata"]["layout"]
    objects = [o["name"] for o in yaml.safe_load((run_dir / "task.yaml").read_text())["scene"]["objects"]]
    twin = {f"/world/twin/run_{r:03d}/{part}" for r in (0, 1) for part in
            [*objects, "robot/tcp", *(f"robot/{j}" for j in JOINTS)]}
    best = read_json(run_dir / "optimizer" / "best_rollout.json")["provenance"]["run"]
    return {*(f"/world/tracks/video_{s:03d}/{o}" for s in (0, 1) for o in tracked),
            *(f"/reference/{name}" for name in layout), "/reference/weight", *twin, f"/images/twin/run_{best:03d}"}


def test_every_entity_is_on_the_video_clock(ran: tuple[Path, Path, str]) -> None:
    run_dir, path, _ = ran
    recording = read(path)
    expected = expected_entities(run_dir)
    assert set(recording.frames) == expected
    assert all(recording.frames[e] == FRAMES for e in expected), recording.frames
    assert {"/world/camera", "/world/camera/rgb", "/world/camera/depth"} <= recording.static
    entity = "/world/tracks/video_000/block"
    assert recording.column(entity, "frame") == list(range(FRAMES))
    assert np.array(recording.column(entity, "time")) * 1e-9 == pytest.approx(np.arange(FRAMES) / FPS)


def test_the_twin_entities_are_the_replayed_best_executions(ran: tuple[Path, Path, str], twin_registry: Registry) -> None:
    from caster_core.predicates import evaluate_rollout
    from caster_core.rerun_recording import best_executions, replay_execution
    from caster_core.tasks import load_task_file

    run_dir, path, _ = ran
    recording = read(path)
    task = load_task_file(run_dir / "task.yaml")
    task = task.model_copy(update={"horizon_s": min(task.horizon_s, FRAMES / FPS)})  # the run's clock, as the runner judges
    simulator = twin_registry.find("mujoco", "simulator").spec
    best = best_executions(run_dir / "optimizer")
    assert sorted(best) == [0, 1]
    for run, stem in best.items():
        record = read_json(run_dir / "optimizer" / f"run_{run:03d}.json")
        chosen = min(record["executions"], key=lambda x: (not x["success"], x["cost"]))
        assert stem.name == f"run_{run:03d}_exec_{chosen['execution']}"
        _, rollout = replay_execution(task, stem, simulator.create)
        assert bool(evaluate_rollout(task.success, task, rollout).passed[0]) == chosen["success"]  # the judged world
        j = rollout.object_names.index("block")
        logged = np.array(recording.column(f"/world/twin/run_{run:03d}/block", "Transform3D:translation"))
        assert logged.reshape(FRAMES, 3) == pytest.approx(rollout.object_poses[0, :, j, :3], abs=1e-6)


def test_a_resumed_run_records_the_same_and_replaces_the_file(ran: tuple[Path, Path, str], twin_registry: Registry,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    run_dir, path, spec = ran
    again = path.with_name("again.rrd")
    again.write_text("an older file")
    code, out, err = caster(twin_registry, capsys, "pipeline", "run", spec, "--out", str(run_dir), "--resume", "--rerun", str(again))
    assert code == 0, err
    assert f"rerun recording: {again}" in out
    first, second = read(path), read(again)
    assert first.frames == second.frames and first.static == second.static
    assert not list(path.parent.glob(f"{TEMP_PREFIX}*"))


def test_a_failed_write_keeps_the_old_file(ran: tuple[Path, Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from caster_core import rerun_recording

    run_dir, _, _ = ran
    old = tmp_path / "old.rrd"
    old.write_text("an older file")

    def broken(*_: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(rerun_recording, "_log_tracks", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        rerun_recording.write_recording(run_dir, old)
    assert old.read_text() == "an older file" and sorted(p.name for p in tmp_path.iterdir()) == ["old.rrd"]


@pytest.mark.parametrize("target, overrides, fragment", [
    ("run.txt", [], "a rerun recording ends in .rrd"),
    ("missing/run.rrd", [], "does not exist"),
    ("run.rrd", ["--set", "pipeline=stack"], "is a stack spec"),
])
def test_bad_paths_stop_the_run_before_it_starts(tmp_path: Path, twin_registry: Registry, capsys: pytest.CaptureFixture[str],
                                                 target: str, overrides: list[str], fragment: str) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC))
    code, _, err = caster(twin_registry, capsys, "pipeline", "run", str(spec), *overrides, "--out", str(tmp_path / "run"),
                          "--rerun", str(tmp_path / target))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 2 and fragment in lines[0] and lines[1].startswith("hint: ")
    assert not (tmp_path / "run").exists()


def test_without_rerun_installed_the_hint_says_what_to_install(tmp_path: Path, twin_registry: Registry,
                                                               capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC))
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    code, _, err = caster(twin_registry, capsys, "pipeline", "run", str(spec), "--out", str(tmp_path / "run"),
                          "--rerun", str(tmp_path / "run.rrd"))
    assert code == 2, err
    assert err.strip().splitlines() == [err.strip().splitlines()[0], "hint: pip install 'caster-core[rerun]'"]
    assert err.startswith("error: --rerun needs rerun-sdk") and not (tmp_path / "run").exists()
