"""Video artifacts: the depth sidecar's stored form follows the provenance (uint16 mm for
``depth: metric``, float16 otherwise), reads back as float32, and old float32 sidecars of
earlier run directories still load."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.pipeline.artifacts import load_video, save_video
from caster_core.types import Video


def video(provenance: dict, depth: np.ndarray | None) -> Video:
    frames = np.zeros((4, 16, 24, 3), np.uint8)
    frames[:, 4:12, 6:18] = 200
    return Video(frames=frames, fps=12.0, depth=depth, provenance=provenance)


@pytest.fixture
def depth() -> np.ndarray:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 2.5, size=(4, 16, 24)).astype(np.float32)
    depth[:, :2] = 0.0
    return depth


@pytest.mark.parametrize("provenance, key, tolerance", [
    ({"depth": "metric"}, "first_mm", lambda d: 0.0005 + 1e-6),
    ({"depth": "monocular"}, "first_f16", lambda d: 2.0**-11 * d),
    ({}, "first_f16", lambda d: 2.0**-11 * d),
])
def test_depth_is_stored_compactly_by_its_kind_and_read_back_as_float32(tmp_path, depth, provenance, key, tolerance) -> None:
    files = save_video(tmp_path, "seed_000", video(provenance, depth))
    assert tmp_path / "seed_000.depth.npz" in files
    with np.load(tmp_path / "seed_000.depth.npz") as data:
        assert key in data.files and "depth" not in data.files
    back = load_video(tmp_path, "seed_000")
    assert back.depth is not None and back.depth.dtype == np.float32
    assert np.all(np.abs(back.depth - depth) <= tolerance(depth))
    np.testing.assert_array_equal(back.depth == 0, depth == 0)
    assert dict(back.provenance) == provenance


def test_a_video_without_depth_writes_no_sidecar(tmp_path) -> None:
    files = save_video(tmp_path, "seed_000", video({}, None))
    assert not (tmp_path / "seed_000.depth.npz").exists() and len(files) == 2
    assert load_video(tmp_path, "seed_000").depth is None


def test_old_float32_sidecars_still_load(tmp_path, depth) -> None:
    save_video(tmp_path, "seed_000", video({"depth": "metric"}, None))
    np.savez_compressed(tmp_path / "seed_000.depth.npz", depth=depth)  # an earlier run directory
    back = load_video(tmp_path, "seed_000")
    np.testing.assert_array_equal(back.depth, depth)
