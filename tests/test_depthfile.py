"""Depth sidecar files: metric depth round-trips within 1 mm as uint16 mm, relative depth within
float16 precision at any range, 0 stays 0, old float32 files still read, and a still
background costs next to nothing."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.depthfile import MAX_MM, decode_depth, encode_depth, kind_of, load_depth, read_depth, save_depth
from caster_core.errors import BadInputError

F16_EPS = 2.0**-11  # float16 rounding: half its 10-bit mantissa step


def random_depth(rng: np.random.Generator, low: float, high: float, shape=(6, 12, 16)) -> np.ndarray:
    """Log-uniform depth in [low, high] with about a fifth of the pixels unknown (0)."""
    depth = np.exp(rng.uniform(np.log(low), np.log(high), size=shape)).astype(np.float32)
    depth[rng.random(shape) < 0.2] = 0.0
    return depth


def test_metric_depth_round_trips_within_a_millimetre(tmp_path) -> None:
    depth = random_depth(np.random.default_rng(0), 0.05, 60.0)
    path = tmp_path / "a.depth.npz"
    save_depth(path, depth, "metric")
    back, kind = read_depth(path)
    assert kind == "metric" and back.dtype == np.float32 and back.shape == depth.shape
    assert np.abs(back - depth).max() <= 0.0005 + 1e-6  # rounding to the nearest mm
    np.testing.assert_array_equal(back == 0, depth == 0)  # 0 stays 0, known stays known
    with np.load(path) as data:
        assert str(data["kind"]) == "metric" and data["first_mm"].dtype == np.uint16 and data["first_mm"].shape == (12, 16)
        assert data["changed"].shape == (5, 12 * 16 // 8) and data["values_mm"].dtype == np.uint16


def test_metric_edge_values_are_clipped_or_unknown() -> None:
    depth = np.array([[[0.0, 1e-5, 0.0004, 65.535, 70.0, np.inf, -1.0, np.nan, 1.2344, 1.2346]]], np.float32)
    back, _ = decode_depth(encode_depth(depth, "metric"))
    expected = [0.0, 0.001, 0.001, 65.535, MAX_MM / 1000, 0.0, 0.0, 0.0, 1.234, 1.235]
    np.testing.assert_allclose(back[0, 0], expected, atol=1e-6)  # tiny known depth stays known (1 mm)


@pytest.mark.parametrize("low, high", [(0.3, 3.0), (1e-6, 1e-4), (10.0, 1e7), (0.01, 5e4)])
def test_relative_depth_round_trips_within_float16_precision_at_any_range(tmp_path, low, high) -> None:
    depth = random_depth(np.random.default_rng(1), low, high)
    path = tmp_path / "r.depth.npz"
    save_depth(path, depth, "relative")
    back, kind = read_depth(path)
    assert kind == "relative" and back.dtype == np.float32
    known = depth > 0
    np.testing.assert_array_equal(back > 0, known)
    # stored / scale (scale <= 2 x the peak): values above 2**-13 of the peak are float16
    # normals, with relative error <= 2**-11; smaller ones are subnormals, still known
    normal = known & (depth >= depth.max() * 2.0**-13)
    assert np.all(np.abs(back[normal] - depth[normal]) <= F16_EPS * depth[normal])
    assert np.all(back[~normal & known] > 0)


def test_relative_depth_far_below_the_peak_stays_known() -> None:
    depth = np.array([[[1.0, 1e-3, 1e-9, 0.0]]], np.float32)
    back, _ = decode_depth(encode_depth(depth, "relative"))
    assert back[0, 0, 0] == 1.0 and back[0, 0, 1] == pytest.approx(1e-3, rel=0.01)
    assert 0 < back[0, 0, 2] < 1e-6 and back[0, 0, 3] == 0.0


def test_all_unknown_depth_round_trips() -> None:
    zeros = np.zeros((3, 4, 5), np.float32)
    for kind in ("metric", "relative"):
        back, _ = decode_depth(encode_depth(zeros, kind))
        np.testing.assert_array_equal(back, zeros)


def test_old_float32_files_still_read(tmp_path) -> None:
    depth = random_depth(np.random.default_rng(2), 0.2, 3.0)
    path = tmp_path / "old.depth.npz"
    np.savez_compressed(path, depth=depth)  # what save_video wrote before
    back, kind = read_depth(path)
    assert kind is None and back.dtype == np.float32
    np.testing.assert_array_equal(back, depth)
    np.testing.assert_array_equal(load_depth(path), depth)


def test_hand_written_dense_files_read(tmp_path) -> None:
    mm = np.array([[[0, 1000, 2500]], [[0, 1001, 2499]]], np.uint16)
    np.savez(tmp_path / "m.npz", depth_mm=mm, kind="metric")
    np.testing.assert_allclose(load_depth(tmp_path / "m.npz"), mm / 1000.0, atol=1e-7)
    f16 = np.array([[[0.0, 0.5, 2.0]]], np.float16)
    np.savez(tmp_path / "r.npz", depth_f16=f16)
    np.testing.assert_array_equal(load_depth(tmp_path / "r.npz"), f16.astype(np.float32))


def test_only_changed_pixels_are_stored_and_files_are_deterministic(tmp_path) -> None:
    rng = np.random.default_rng(3)
    depth = np.repeat(rng.uniform(0.5, 2.0, size=(1, 48, 64)).astype(np.float32), 30, axis=0)
    depth[10:20, 5:15, 5:15] = 0.4  # something passes in front for 10 frames
    depth[25, 0, 0] += 1e-5  # below a code's step (1 mm; float16: 2**-11 relative): no code changes
    depth[27:, 1, 1] += 0.01  # a lasting change of 1 cm at frame 27
    expected = {9: 100, 19: 100, 26: 1}  # rows of `changed`: frames 10, 20 and 27
    for kind, unit in (("metric", "mm"), ("relative", "f16")):
        arrays = encode_depth(depth, kind)
        per_frame = [int(np.unpackbits(row).sum()) for row in arrays["changed"]]
        assert {t: n for t, n in enumerate(per_frame) if n} == expected
        assert arrays[f"values_{unit}"].size == sum(expected.values())
        np.testing.assert_array_equal(decode_depth(arrays)[0] > 0, depth > 0)
        save_depth(tmp_path / "a.npz", depth, kind)
        save_depth(tmp_path / "b.npz", depth, kind)
        assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
        assert (tmp_path / "a.npz").stat().st_size < depth.nbytes / 20


def test_the_kind_comes_from_the_provenance_and_must_be_known() -> None:
    assert kind_of({"depth": "metric"}) == "metric"
    for provenance in ({}, {"depth": "monocular"}, {"depth": "relative"}, {"depth": "unmarked"}, {"depth": None}):
        assert kind_of(provenance) == "relative"
    with pytest.raises(ValueError, match="kind"):
        encode_depth(np.ones((1, 2, 2), np.float32), "metres")  # type: ignore[arg-type]


def test_a_file_without_depth_is_a_clear_error(tmp_path) -> None:
    np.savez(tmp_path / "x.npz", other=np.ones(3))
    with pytest.raises(BadInputError, match="first_mm, first_f16, depth_mm, depth_f16, depth"):
        load_depth(tmp_path / "x.npz")
    arrays = encode_depth(np.stack([np.ones((4, 8), np.float32), np.full((4, 8), 2.0, np.float32)]), "metric")
    np.savez(tmp_path / "cut.npz", **{**arrays, "values_mm": arrays["values_mm"][:-1]})
    with pytest.raises(BadInputError, match="cut short"):
        load_depth(tmp_path / "cut.npz")
