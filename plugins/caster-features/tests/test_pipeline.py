"""caster and mimic as the pipeline's feature_extractor stage, with the core's fakes upstream."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from caster_core.pipeline.runner import run_pipeline
from caster_core.pipeline.spec import load_pipeline
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs
from caster_features.specs import CASTER, MIMIC, TASK


def write_spec(folder: Path, features: dict) -> Path:
    spec = {
        "format": 1,
        "name": "features-e2e",
        "seed": 0,
        "task": "tiny_block_in_bowl",
        "num_videos": 3,
        "clock": {"num_frames": 24, "fps": 24},
        "stages": {
            "simulator": {"plugin": "fake_simulator"},
            "video_generator": {"plugin": "fake_video"},
            "validator": {"plugin": "fake_validator", "threshold": 0.0},
            "tracker": {"plugin": "fake_tracker"},
            "feature_extractor": features,
        },
    }
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.parametrize(("features", "k"), [({"plugin": "caster", "temperature_m2": 0.01}, 3), ({"plugin": "mimic"}, 12)])
def test_feature_stage_writes_the_reference(tmp_path, features, k) -> None:
    registry = Registry.from_specs([*fake_specs(), CASTER, MIMIC, TASK])
    result = run_pipeline(load_pipeline(write_spec(tmp_path, features), registry), registry, tmp_path / "run")
    assert result.reference is not None and result.reference.reference.shape == (24, k)
    assert np.all((result.reference.weights > 0) & (result.reference.weights <= 1))
    saved = json.loads((tmp_path / "run" / "feature_extractor" / "reference.json").read_text())
    assert len(saved["metadata"]["columns"]) == k
