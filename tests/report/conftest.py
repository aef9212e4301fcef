"""A tiny run directory and a tiny bench directory, made once per session on the tiny task
with the fakes of caster_core.testing (videos, verdicts, tracks, features), the real ``mujoco``
twin and the real ``cem`` / ``replay`` optimizers, 72 frames at 24 fps: a few seconds. The
tests copy them before writing reports into them."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from caster_core.registry import Registry
from caster_core.testing.fixtures import tiny_pipeline_spec

TASK = "tiny_block_in_bowl"


def method_spec(name: str) -> dict[str, Any]:
    optimizer = {"plugin": "replay"} if name == "retarget" else {"plugin": "cem", "population": 4, "iterations": 2}
    return tiny_pipeline_spec(name, optimizer, num_videos=3)


@pytest.fixture(scope="session")
def made_bench(tmp_path_factory: pytest.TempPathFactory, twin_registry: Registry) -> Path:
    """``caster bench`` of ``retarget`` and ``caster`` on the tiny task (read it, do not write)."""
    from caster_core.bench import run_bench

    root = tmp_path_factory.mktemp("report_bench")
    pipelines = root / "pipelines"
    pipelines.mkdir()
    for name in ("retarget", "caster"):
        (pipelines / f"{name}.yaml").write_text(yaml.safe_dump(method_spec(name)))
    run_bench(["retarget", "caster"], [TASK], root / "bench", registry=twin_registry, pipelines_dir=pipelines)
    return root / "bench"


@pytest.fixture
def bench_dir(made_bench: Path, tmp_path: Path) -> Path:
    """A copy of the tiny bench for one test to write into."""
    return Path(shutil.copytree(made_bench, tmp_path / "bench"))


@pytest.fixture
def run_dir(made_bench: Path, tmp_path: Path) -> Path:
    """A copy of the tiny bench's ``caster`` run directory (a plain run of `caster pipeline run`)."""
    return Path(shutil.copytree(made_bench / TASK / "caster", tmp_path / "run"))
