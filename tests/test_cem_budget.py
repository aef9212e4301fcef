"""benchmarks/cem_budget.py: its budget variants are the shipped method files with only the
optimizer's budget and the video seeds changed, and they share their videos in one bench."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml

from caster_core.bench import _load, _shared_stages
from caster_core.registry import Registry

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study():  # noqa: ANN201
    spec = importlib.util.spec_from_file_location("cem_budget", ROOT / "benchmarks" / "cem_budget.py")
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def test_budgets_parse_and_bad_ones_say_why(study) -> None:  # noqa: ANN001
    assert study.parse_budgets("16x4, 32X8") == [(16, 4), (32, 8)]
    for bad in ("16", "1x4", "16x0", "ax4"):
        with pytest.raises(SystemExit, match="--budgets"):
            study.parse_budgets(bad)


def test_variants_change_only_the_budget_and_the_video_seeds(study, tmp_path: Path) -> None:  # noqa: ANN001
    names = study.method_files(tmp_path, [(16, 4), (32, 8)], 100)
    assert names == ["mimic_16x4", "caster_16x4", "mimic_32x8", "caster_32x8"]
    for name in names:
        method, budget = name.split("_")
        shipped = yaml.safe_load((ROOT / "pipelines" / f"{method}.yaml").read_text())
        data = yaml.safe_load((tmp_path / f"{name}.yaml").read_text())
        optimizer = data["stages"].pop("optimizer")
        assert (optimizer.pop("population"), optimizer.pop("iterations")) == tuple(int(v) for v in budget.split("x"))
        shipped_optimizer = shipped["stages"].pop("optimizer")
        shipped_optimizer.pop("population"), shipped_optimizer.pop("iterations")
        assert optimizer == shipped_optimizer
        assert data.pop("first_video_seed") == 100
        assert data == shipped


def test_every_variant_of_a_task_shares_the_first_ones_videos(study, tmp_path: Path) -> None:  # noqa: ANN001
    registry = Registry.discover()
    names = study.method_files(tmp_path, [(16, 4), (32, 8)], 100)
    plans = [_load(tmp_path, name, "close_lid", registry, None, False) for name in names]
    for name, plan in zip(names[1:], plans[1:]):
        assert "video_generator" in _shared_stages(plans[0], plan, (names[0], name))
