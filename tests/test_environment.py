"""What produced a result: the environment report, the tested engine ranges and their warning,
`caster --version`, and the `environment` entry of a run's manifest."""

from __future__ import annotations

from importlib import metadata

import pytest
import yaml
from structlog.testing import capture_logs

from caster_core import environment
from caster_core.cli.main import main
from caster_core.environment import (
    environment_report,
    release_tuple,
    untested_versions,
    warn_untested,
)
from caster_core.logs import get_logger
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.runner import run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs


def installed(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def test_report_has_the_documented_keys_and_types() -> None:
    report = environment_report()
    assert set(report) == {"versions", "python", "platform", "cpu_model", "cpu_count", "threads", "mujoco_gl"}
    assert list(report["versions"])[:5] == ["caster-core", "mujoco", "pybullet", "pin", "numpy"]
    assert all(v is None or isinstance(v, str) for v in report["versions"].values())
    assert isinstance(report["python"], str) and isinstance(report["platform"], str)
    assert isinstance(report["cpu_model"], str) and report["cpu_model"]
    assert report["cpu_count"] is None or (isinstance(report["cpu_count"], int) and report["cpu_count"] >= 1)
    assert set(report["threads"]) == {"OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"}
    assert report["mujoco_gl"] is None or isinstance(report["mujoco_gl"], str)


def test_versions_are_the_installed_distributions() -> None:
    versions = environment_report()["versions"]
    for name in ("mujoco", "numpy"):
        assert versions[name] == installed(name)
    assert any(name.startswith("opencv") for name in versions)
    assert versions.get("torch") == installed("torch")  # listed only when installed


def test_thread_variables_and_mujoco_gl_are_read_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    report = environment_report()
    assert report["threads"]["OMP_NUM_THREADS"] == "3" and report["threads"]["MKL_NUM_THREADS"] is None
    assert report["mujoco_gl"] == "egl"


def test_absent_engines_are_none_and_torch_is_left_out(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(environment, "_installed_version", lambda name: "2.0.0" if name == "numpy" else None)
    versions = environment.engine_versions()
    assert versions["numpy"] == "2.0.0" and versions["mujoco"] is None and versions["opencv-python-headless"] is None
    assert "torch" not in versions


def test_another_opencv_distribution_is_reported_under_its_name(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(environment, "_installed_version", lambda name: "4.9.0" if name == "opencv-python" else None)
    versions = environment.engine_versions()
    assert versions["opencv-python"] == "4.9.0" and "opencv-python-headless" not in versions


def test_installed_engines_are_in_their_tested_ranges() -> None:
    assert untested_versions(environment.engine_versions()) == []


def test_release_tuple_reads_the_numeric_release() -> None:
    assert release_tuple("2.13.0+cpu") == (2, 13)
    assert release_tuple("4.3") == release_tuple("4.3.0")
    assert release_tuple("5.1.0.95") == (5, 1, 0, 95)
    with pytest.raises(ValueError):
        release_tuple("unknown")


def test_untested_versions_flags_below_and_above_only() -> None:
    messages = untested_versions({"mujoco": "4.0.0", "pybullet": "3.3.0", "numpy": "2.4.6", "pin": None, "torch": "9.0"})
    assert messages == [
        "mujoco 4.0.0 is outside the tested range >=4.0.1,<4.3; physics results may differ from the documented figures",
        "pybullet 3.3.0 is outside the tested range >=3.2.7,<3.3; physics results may differ from the documented figures",
    ]
    assert untested_versions({"mujoco": "4.0.1", "pybullet": "3.2.99", "numpy": "2.4.6"}) == []
    assert untested_versions({"numpy": "dev"}) == [
        "numpy dev is outside the tested range >=2.4,<2.5; physics results may differ from the documented figures"]


def test_an_untested_version_is_warned_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(environment, "_WARNED", set())
    versions = {"mujoco": "4.3.0", "numpy": "2.4.1"}
    with capture_logs() as logs:
        first = warn_untested(get_logger(), versions)
        second = warn_untested(get_logger(), versions)
    assert first == untested_versions(versions) and len(first) == 1 and second == []
    warnings = [entry for entry in logs if entry["log_level"] == "warning"]
    assert len(warnings) == 1
    assert warnings[0]["event"].startswith("mujoco 4.3.0 is outside the tested range >=4.0.1,<4.3")
    assert warnings[0]["distribution"] == "mujoco"


@pytest.mark.parametrize("args", [["--version"], ["version"]])
def test_version_lines(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"caster-core {environment.engine_versions()['caster-core']}"
    assert f"mujoco {installed('mujoco') or 'not installed'}" in lines
    assert f"numpy {installed('numpy')}" in lines
    assert lines[-1].startswith("python 3.")
    assert lines == environment.version_lines()


def test_version_lines_say_not_installed() -> None:
    lines = environment.version_lines({"caster-core": "0.1.0", "mujoco": None})
    assert lines[:2] == ["caster-core 0.1.0", "mujoco not installed"] and lines[2].startswith("python ")


def test_a_run_manifest_records_the_environment(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    spec = {
        "name": "environment", "task": "tiny_block_in_bowl", "num_videos": 1, "clock": {"num_frames": 6, "fps": 24},
        "stages": {"simulator": {"plugin": "fake_simulator"}, "video_generator": {"plugin": "fake_video"}},
    }
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    registry = Registry.from_specs(fake_specs())
    resolved = load_pipeline(tmp_path / "spec.yaml", registry)
    run_pipeline(resolved, registry, tmp_path / "run")
    manifest = read_json(tmp_path / "run" / "manifest.json")
    assert manifest["caster_core_version"] and manifest["plugins"]  # the earlier keys stay
    env = manifest["environment"]
    assert env["versions"]["mujoco"] == installed("mujoco")
    assert isinstance(env["cpu_model"], str) and env["cpu_count"] == environment_report()["cpu_count"]
    assert env["mujoco_gl"] == "osmesa"
