"""``depth_anything`` on a tiny random Depth Anything model saved with save_pretrained and loaded
from that folder on the CPU: contracts, the disparity-to-depth rule, errors, the listing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import MissingFileError
from caster_core.testing.hidden import caster_without
from caster_core.types import Video
from caster_depth_anything.estimator import disparity_to_relative_depth
from caster_depth_anything.specs import DEPTH_ANYTHING

REPO = Path(__file__).resolve().parents[3]


def test_relative_depth_is_proportional_to_true_depth_and_aligns_affinely():
    rng = np.random.default_rng(0)
    depth_m = rng.uniform(0.4, 1.6, size=(4, 12, 16))
    disparity = 3.7 / depth_m  # what an ideal relative model predicts: scale unknown, no shift
    relative = disparity_to_relative_depth(disparity, 0.01)
    assert relative.dtype == np.float32 and relative.shape == depth_m.shape
    ratio = relative / depth_m
    assert np.allclose(ratio, ratio.flat[0], rtol=1e-5)  # one scale for the whole clip
    a, b = np.linalg.lstsq(np.c_[relative.ravel(), np.ones(relative.size)], depth_m.ravel(), rcond=None)[0]
    assert np.allclose(a * relative + b, depth_m, atol=1e-5)  # the tracker's affine fit makes it metric


def test_tiny_disparity_is_unknown_and_nothing_is_negative():
    disparity = np.array([[[1.0, 2.0, 0.001, 0.0, np.nan, -1.0]]])
    relative = disparity_to_relative_depth(disparity, 0.01)
    assert relative[0, 0, 0] == pytest.approx(1.0) and relative[0, 0, 1] == pytest.approx(0.5)  # median of 1, 2, 0.001 is 1
    assert (relative[0, 0, 2:] == 0).all()
    assert (disparity_to_relative_depth(np.zeros((1, 2, 2)), 0.01) == 0).all()


def _video(frames: int = 5, width: int = 64, height: int = 48) -> Video:
    rng = np.random.default_rng(1)
    return Video(frames=rng.integers(0, 255, size=(frames, height, width, 3), dtype=np.uint8), fps=24.0)


@pytest.fixture
def estimator_factory(tmp_path):
    pytest.importorskip("torch", reason="needs caster-depth-anything[models]: the full set-up (requirements/full.txt)")
    pytest.importorskip("transformers", reason="needs caster-depth-anything[models]: the full set-up (requirements/full.txt)")
    from caster_depth_anything.tiny import save_tiny_model

    def build(kind: str = "relative", **overrides):
        folder = save_tiny_model(tmp_path / kind, depth_estimation_type=kind)
        return DEPTH_ANYTHING.create({"model_path": str(folder), "device": "cpu", **overrides})

    return build


# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice.
@pytest.mark.slow
def test_contracts(tmp_path):
    pytest.importorskip("torch", reason="needs caster-depth-anything[models]: the full set-up (requirements/full.txt)")
    pytest.importorskip("transformers", reason="needs caster-depth-anything[models]: the full set-up (requirements/full.txt)")
    from caster_core.testing import check_plugin

    report = check_plugin(DEPTH_ANYTHING)
    assert report.passed, [r.message for r in report.results if not r.passed]


def test_estimate_shape_batches_and_input_size(estimator_factory):
    video = _video(frames=5, width=64, height=48)
    estimator = estimator_factory(batch_size=8)
    assert estimator.depth_kind == "relative"  # the runner stores its depth as float16
    whole = estimator.estimate(video)
    assert whole.shape == (5, 48, 64) and whole.dtype == np.float32
    assert np.isfinite(whole).all() and (whole >= 0).all() and (whole > 0).mean() > 0.5
    single = estimator_factory(batch_size=1).estimate(video)
    # batching does not change a frame's depth beyond float32 rounding; torch's CPU kernels pick
    # other summation orders per CPU and batch size (an AMD CPU gave a relative 1.3e-4), so the
    # tolerance is 1e-3 relative, still far below what a wrong frame order or batch mix-up gives
    np.testing.assert_allclose(single, whole, rtol=1e-3, atol=1e-6)
    larger = estimator_factory(input_size=56).estimate(video)
    assert larger.shape == (5, 48, 64) and not np.allclose(larger, whole)


def test_metric_model_returns_its_metres(estimator_factory):
    estimator = estimator_factory("metric")
    assert estimator.depth_kind == "metric"  # the runner stores its depth as uint16 mm
    depth = estimator.estimate(_video(frames=2))
    assert depth.shape == (2, 48, 64) and (depth >= 0).all() and (depth <= 20).all() and depth.max() > 0


def test_missing_and_wrong_folders_are_named(tmp_path):
    pytest.importorskip("torch", reason="needs caster-depth-anything[models]: the full set-up (requirements/full.txt)")
    missing = tmp_path / "Depth-Anything-V2-Small-hf"
    with pytest.raises(MissingFileError) as info:
        DEPTH_ANYTHING.create({"model_path": str(missing), "device": "cpu"})
    assert str(missing) in info.value.message and "hf download" in info.value.hint
    from caster_depth_anything.tiny import save_tiny_model

    folder = save_tiny_model(tmp_path / "tiny")
    (folder / "preprocessor_config.json").unlink()
    with pytest.raises(MissingFileError, match="incomplete: missing preprocessor_config.json"):
        DEPTH_ANYTHING.create({"model_path": str(folder), "device": "cpu"})
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, "model_type": "dpt"}))
    (folder / "preprocessor_config.json").write_text("{}")
    with pytest.raises(MissingFileError, match="'dpt' model, not depth_anything"):
        DEPTH_ANYTHING.create({"model_path": str(folder), "device": "cpu"})


def test_listed_as_not_installed_without_the_extra():
    listed = caster_without({"torch", "transformers"}, "plugins", "list", "--json", "--kind", "depth_estimator", cwd=REPO)
    assert listed.returncode == 0, listed.stderr
    entry = {e["name"]: e for e in json.loads(listed.stdout)}["depth_anything"]
    assert entry["status"] == "not installed" and {"torch", "transformers"} <= set(entry["missing"])
    assert entry["install"] == "pip install -e 'plugins/caster-depth-anything[models]'"
