"""benchmarks/temporal_iou.py with ``contact`` on tiny demonstration folders."""

from __future__ import annotations

import io
import json
import runpy
from pathlib import Path

from caster_core.demos import save_demo
from caster_core.registry import Registry
from caster_core.testing.demo_fixtures import tiny_demonstration
from caster_temporal.specs import CONTACT

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "temporal_iou.py"


def test_contact_scores_the_tiny_demonstrations(tmp_path: Path) -> None:
    for variant in ("pick_place", "two_picks", "missed_grasp"):
        for seed in (0, 1):
            save_demo(tmp_path / f"{variant}_{seed}", *tiny_demonstration(variant, seed=seed))
    main = runpy.run_path(str(SCRIPT))["main"]
    out = io.StringIO()
    result = main([str(tmp_path)], registry=Registry.from_specs([CONTACT]), out=out)
    assert json.loads(out.getvalue().splitlines()[-1])["mean_iou"] == result["mean_iou"]
    assert result["demos"] == 6 and result["count_ok"] == 6
    assert result["mean_iou"] > 0.95 and result["mean_boundary_error_s"] < 0.1 and result["mean_entity_agreement"] == 1.0
