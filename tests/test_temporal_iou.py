"""benchmarks/temporal_iou.py: segments matched in order by name, IoU, boundary error and entity
agreement per demonstration, the last line one JSON object."""

from __future__ import annotations

import importlib.util
import io
import json
import sys
from pathlib import Path

import pytest

from caster_core.demos import SkillSegment, save_demo
from caster_core.registry import Registry
from caster_core.testing.demo_fixtures import tiny_demonstration
from caster_core.testing.fakes.temporal import FAKE_TEMPORAL_SEGMENTER

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("temporal_iou", ROOT / "benchmarks" / "temporal_iou.py")
temporal_iou = importlib.util.module_from_spec(spec)
sys.modules["temporal_iou"] = temporal_iou
spec.loader.exec_module(temporal_iou)


def seg(name: str, start: int, end: int, *entities: str) -> SkillSegment:
    entities = entities or ("block",)
    return SkillSegment(name, start, end, entities, entities[-1])


def test_segments_are_matched_in_order_by_name() -> None:
    truth = [seg("pick", 0, 10), seg("place", 10, 20, "block", "bowl"), seg("pick", 20, 30), seg("place", 30, 40, "block", "bowl")]
    # One pick missed: the remaining ones match the truth's in order, the best-overlapping way.
    predicted = [seg("pick", 0, 12), seg("place", 12, 40, "block", "bowl")]
    pairs = temporal_iou.match_in_order(predicted, truth)
    assert pairs == [(0, 0), (1, 3)]  # (12, 40) overlaps the last place more than the first
    assert temporal_iou.match_in_order([seg("place", 0, 5)], [seg("pick", 0, 5)]) == []
    assert temporal_iou.match_in_order([seg("pick", 20, 30)], truth[:3]) == [(0, 2)]


def test_score_counts_missed_and_extra_segments() -> None:
    truth = [seg("pick", 0, 10), seg("place", 10, 20, "block", "bowl")]
    perfect = temporal_iou.score(truth, truth, fps=10.0)
    assert perfect["iou"] == 1.0 and perfect["boundary_error_s"] == 0.0 and perfect["entity_agreement"] == 1.0
    late = temporal_iou.score([seg("pick", 0, 15), seg("place", 15, 20, "block", "mug")], truth, fps=10.0)
    assert late["iou"] == pytest.approx((10 / 15 + 5 / 10) / 2)
    assert late["boundary_error_s"] == pytest.approx((0 + 0.5 + 0.5 + 0) / 4) and late["entity_agreement"] == 0.5
    half = temporal_iou.score(truth[:1], truth, fps=10.0)
    assert half["iou"] == 0.5 and not half["count_ok"]
    assert temporal_iou.score([], [], fps=10.0)["iou"] == 1.0
    assert temporal_iou.score([], truth, fps=10.0)["boundary_error_s"] is None


def test_the_script_prints_a_line_per_demo_and_the_figures_last(tmp_path: Path) -> None:
    for variant in ("pick_place", "two_picks", "no_grasp"):
        save_demo(tmp_path / "demos" / variant, *tiny_demonstration(variant))
    out = io.StringIO()
    registry = Registry.from_specs([FAKE_TEMPORAL_SEGMENTER])
    result = temporal_iou.main([str(tmp_path / "demos"), "--segmenter", "fake_temporal_segmenter",
                                "--config", '{"settle_s": 0.25}'], registry=registry, out=out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 + 3 + 1 + 1
    assert json.loads(lines[-1]) == json.loads(json.dumps(result))
    assert result["demos"] == 3 and result["count_ok"] == 3 and result["mean_iou"] > 0.95
    assert result["mean_entity_agreement"] == 1.0 and result["mean_boundary_error_s"] < 0.1
    assert [row["demo"] for row in result["per_demo"]] == ["no_grasp", "pick_place", "two_picks"]
