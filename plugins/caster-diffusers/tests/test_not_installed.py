"""Without the ``models`` extra the generators are listed as not installed with the pip command,
their configs still validate, and nothing else is affected. Runs with or without the extra: a
subprocess hides torch and diffusers (their distribution metadata and their imports)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from caster_core.testing.hidden import caster_without

PLUGIN = Path(__file__).resolve().parents[1]
REPO = PLUGIN.parents[1]
NAMES = {"hunyuanvideo15", "wan22", "ltx2", "ltx", "cogvideox"}

def _caster_without_extra(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return caster_without({"torch", "diffusers"}, *args, cwd=cwd, watch=("torch", "diffusers", "transformers"))


def _installed() -> bool:
    from importlib import metadata

    try:
        metadata.distribution("caster-diffusers")
    except metadata.PackageNotFoundError:
        return False
    return True


def _has_twin_and_tasks() -> bool:
    from caster_core.registry import Registry

    registry = Registry.discover()
    return "mujoco" in registry.names("simulator") and "paper" in registry.names("task_suite")


pytestmark = pytest.mark.skipif(not _installed(), reason="caster-diffusers is not installed")
needs_twin = pytest.mark.skipif(not _has_twin_and_tasks(), reason="the mujoco twin or the paper task suite is not installed")


def test_listed_as_not_installed_with_the_pip_command():
    listed = _caster_without_extra("plugins", "list", "--json")
    assert listed.returncode == 0, listed.stdout + listed.stderr
    data, _, tail = listed.stdout.rpartition("\nHEAVY")
    entries = {(e["kind"], e["name"]): e for e in json.loads(data)}
    assert tail.strip() == "[]"  # nothing heavy was imported
    for name in NAMES:
        entry = entries[("video_generator", name)]
        assert entry["status"] == "not installed", entry
        assert {"torch", "diffusers"} <= set(entry["missing"])
        assert entry["install"] == "pip install -e 'plugins/caster-diffusers[models]'"
    others = [e for (kind, name), e in entries.items() if name not in NAMES]
    # others are unaffected (a plugin that itself needs torch, e.g. depth_anything, is not installed too)
    assert others and all(e["status"] != "not installed" or "torch" in e["missing"] for e in others)
    assert entries[("video_generator", "files")]["status"] == "ok"


@needs_twin
def test_configs_validate_and_building_names_the_pip_command(tmp_path):
    spec = tmp_path / "wan.yaml"
    spec.write_text(
        "format: 1\nname: wan\nseed: 0\ntask: banana_in_pan\nnum_videos: 1\n"
        "stages:\n  simulator: {plugin: mujoco}\n  video_generator: {plugin: wan22, model_path: models/wan, cpu_offload: model}\n"
    )
    validated = _caster_without_extra("pipeline", "validate", str(spec))
    assert validated.returncode == 0, validated.stdout + validated.stderr
    assert "video_generator=wan22" in validated.stdout

    bad = spec.with_name("bad.yaml")
    bad.write_text(spec.read_text().replace("cpu_offload: model", "cpu_offload: always"))
    rejected = _caster_without_extra("pipeline", "validate", str(bad))
    assert rejected.returncode == 2 and "cpu_offload" in rejected.stdout + rejected.stderr

    checked = _caster_without_extra("plugins", "check", "wan22")
    assert checked.returncode == 1
    assert "NOT INSTALLED" in checked.stdout and "pip install -e 'plugins/caster-diffusers[models]'" in checked.stdout


@needs_twin
def test_running_a_pipeline_names_the_pip_command(tmp_path):
    spec = tmp_path / "wan.yaml"
    spec.write_text(
        "format: 1\nname: wan\nseed: 0\ntask: banana_in_pan\nnum_videos: 1\n"
        "stages:\n  simulator: {plugin: mujoco}\n  video_generator: {plugin: wan22, model_path: models/wan}\n"
    )
    ran = _caster_without_extra("pipeline", "run", str(spec), "--out", str(tmp_path / "run"))
    output = ran.stdout + ran.stderr
    assert ran.returncode == 1, output
    assert "wan22: the models extra is not installed (torch is missing)" in output
    assert "pip install -e 'plugins/caster-diffusers[models]'" in output and "Traceback" not in output
