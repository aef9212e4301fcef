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


def observation_arrays(**changes: np.ndarray) -> dict[str, np.ndarray]:
    from caster_core.testing.fixtures import tiny_observation

    obs = tiny_observation()
    arrays = {"rgb": obs.rgb, "depth": obs.depth, "K": obs.intrinsics.K, "X_WC": obs.X_WC}
    arrays.update(changes)
    return arrays


def test_an_observation_takes_uint16_depth_with_its_scale_as_cameras_write_it(tmp_path) -> None:
    from caster_core.pipeline.artifacts import load_observation

    millimetres = np.full((48, 64), 1234, np.uint16)
    millimetres[:4] = 0  # unknown
    np.savez(tmp_path / "camera.npz", **observation_arrays(depth=millimetres, depth_scale=np.float64(0.001)))
    depth = load_observation(tmp_path / "camera.npz").depth
    assert depth.dtype == np.float32 and np.all(depth[:4] == 0) and np.allclose(depth[4:], 1.234)


@pytest.mark.parametrize("changes, message", [
    ({"depth": np.full((48, 64), 1000, np.uint16)}, "uint16 units without depth_scale"),
    ({"depth": np.full((48, 64), 1000, np.uint16), "depth_scale": np.float64(-1.0)}, "depth_scale must be one number > 0"),
    ({"depth_scale": np.float64(0.001)}, "also has a depth_scale"),
    ({"rgb": np.zeros((48, 64), np.uint8)}, "rgb must be uint8 (H, W, 3)"),
    ({"K": np.eye(4)}, "K must be (3, 3)"),
])
def test_a_malformed_observation_is_a_clear_error(tmp_path, changes, message) -> None:
    from caster_core.errors import BadInputError
    from caster_core.pipeline.artifacts import load_observation

    np.savez(tmp_path / "bad.npz", **observation_arrays(**changes))
    with pytest.raises(BadInputError) as info:
        load_observation(tmp_path / "bad.npz")
    assert message in info.value.message and info.value.hint
