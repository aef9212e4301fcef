"""caster_core.standardize: time resampling, centre crop, interpolation, depth, bad arguments."""

from __future__ import annotations

import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.standardize import center_crop_box, source_box, source_indices, standardize_video


def indexed_video(count: int, width: int = 8, height: int = 6) -> np.ndarray:
    """``(count, H, W, 3)`` uniform frames that encode their index: red = index % 256,
    green = index // 256, blue = 77."""
    index = np.arange(count)
    colours = np.stack([index % 256, index // 256, np.full(count, 77)], axis=1).astype(np.uint8)
    return np.broadcast_to(colours[:, None, None, :], (count, height, width, 3)).copy()


def shown_index(frames: np.ndarray) -> list[int]:
    """The source index each frame of an :func:`indexed_video` shows."""
    pixels = frames.reshape(frames.shape[0], -1, 3).astype(int)
    assert np.all(pixels == pixels[:, :1]), "a uniform source frame came out non-uniform (blended?)"
    assert np.all(pixels[:, 0, 2] == 77)
    return [int(r + 256 * g) for r, g, _ in pixels[:, 0]]


def round_half_up(x: Fraction) -> int:
    return int(x + Fraction(1, 2)) if x >= 0 else -1


# --- time ------------------------------------------------------------------------------------


@pytest.mark.parametrize("source, target", [(10, 19), (121, 9), (9, 121), (20, 16), (7, 7), (5, 2)])
def test_stretch_maps_first_to_first_and_last_to_last(source: int, target: int) -> None:
    frames, _ = standardize_video(indexed_video(source), 30.0, target, 24.0, (8, 6), "stretch")
    expected = [round_half_up(Fraction(i * (source - 1), target - 1)) for i in range(target)]
    assert shown_index(frames) == expected
    assert expected[0] == 0 and expected[-1] == source - 1


def test_stretch_ignores_source_fps_and_keeps_order() -> None:
    a, _ = standardize_video(indexed_video(13), 5.0, 30, 24.0, (8, 6), "stretch")
    b, _ = standardize_video(indexed_video(13), 60.0, 30, 24.0, (8, 6), "stretch")
    assert np.array_equal(a, b)
    assert shown_index(a) == sorted(shown_index(a))
    assert set(shown_index(a)) == set(range(13))  # upsampling in time drops no source frame


def test_stretch_to_one_frame_is_the_first_frame() -> None:
    frames, _ = standardize_video(indexed_video(10), 10.0, 1, 24.0, (8, 6), "stretch")
    assert shown_index(frames) == [0]


def test_real_time_shows_the_source_at_i_over_fps() -> None:
    # 10 frames at 30 fps (0.33 s) on a 24 fps clock: frame i shows source position 1.25 i
    frames, _ = standardize_video(indexed_video(10), 30.0, 8, 24.0, (8, 6), "real_time")
    assert shown_index(frames) == [0, 1, 3, 4, 5, 6, 8, 9]


def test_real_time_holds_the_last_frame_past_the_end() -> None:
    # 10 frames at 10 fps = 1 s, asked for 30 frames at 20 fps = 1.5 s
    frames, _ = standardize_video(indexed_video(10), 10.0, 30, 20.0, (8, 6), "real_time")
    index = shown_index(frames)
    assert index[:18] == [round_half_up(Fraction(i, 2)) for i in range(18)]
    assert index[18:] == [9] * 12


def test_real_time_cuts_a_longer_source() -> None:
    frames, _ = standardize_video(indexed_video(80), 24.0, 12, 24.0, (8, 6), "real_time")
    assert shown_index(frames) == list(range(12))


def test_real_time_needs_the_source_frame_rate() -> None:
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(BadInputError, match="source frame rate"):
            standardize_video(indexed_video(4), bad, 4, 24.0, (8, 6), "real_time")


def test_source_indices_are_integers_in_range() -> None:
    index = source_indices(7, 30.0, 50, 12.0, "real_time")
    assert index.dtype == np.int64 and index.min() == 0 and index.max() == 6


# --- space -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "source, target, box",
    [
        ((80, 60), (32, 32), (10, 0, 60, 60)),  # wider than the target: trim the sides
        ((60, 80), (32, 32), (0, 10, 60, 60)),  # taller: trim top and bottom
        ((80, 60), (64, 48), (0, 0, 80, 60)),  # same aspect: no crop
        ((100, 50), (30, 40), (31, 0, 38, 50)),  # 50 * 30 / 40 = 37.5 -> 38 px wide, centred
        ((640, 480), (1280, 720), (0, 60, 640, 360)),
    ],
)
def test_center_crop_box(source: tuple[int, int], target: tuple[int, int], box: tuple[int, int, int, int]) -> None:
    assert center_crop_box(source, target) == box


def test_crop_removes_the_margins_and_keeps_the_centre() -> None:
    frame = np.full((1, 60, 80, 3), 100, dtype=np.uint8)
    frame[:, :, :10] = (255, 0, 0)  # left margin, outside a centred 60x60 window
    frame[:, :, 70:] = (0, 0, 255)  # right margin
    frame[:, 28:32, 38:42] = (0, 255, 0)  # a marker at the centre
    out, _ = standardize_video(frame, 24.0, 1, 24.0, (60, 60))
    assert out.shape == (1, 60, 60, 3)
    assert not np.any(np.all(out == (255, 0, 0), axis=-1)) and not np.any(np.all(out == (0, 0, 255), axis=-1))
    green = np.argwhere(np.all(out[0] == (0, 255, 0), axis=-1))
    assert green.min(axis=0).tolist() == [28, 28] and green.max(axis=0).tolist() == [31, 31]


def test_stretch_keeps_the_whole_frame_with_each_axis_scaled() -> None:
    # a 1280x720 clip of an 848x480 picture: every source pixel lands at (u, v) * (848/1280, 480/720)
    frame = np.full((1, 720, 1280, 3), 100, dtype=np.uint8)
    frame[:, :, :4] = (255, 0, 0)  # a left margin that a crop to 848:480 cuts
    frame[:, 356:364, 1000:1008] = (0, 255, 0)  # a marker right of the centre
    out, _ = standardize_video(frame, 24.0, 1, 24.0, (848, 480), space_mode="stretch")
    assert out.shape == (1, 480, 848, 3)
    assert np.all(out[0, :, 0] == (255, 0, 0))  # the margin survives, shrunk to 2.65 px
    green = np.argwhere(np.all(out[0] == (0, 255, 0), axis=-1))
    centre = green.mean(axis=0)
    assert np.allclose(centre, [(359.5 + 0.5) * 480 / 720 - 0.5, (1003.5 + 0.5) * 848 / 1280 - 0.5], atol=0.5)
    cropped, _ = standardize_video(frame, 24.0, 1, 24.0, (848, 480), space_mode="crop")
    assert not np.any(np.all(cropped[0] == (255, 0, 0), axis=-1))  # the crop trims 4 px a side
    assert source_box((1280, 720), (848, 480), "stretch") == (0, 0, 1280, 720)
    assert source_box((1280, 720), (848, 480), "crop") == center_crop_box((1280, 720), (848, 480)) == (4, 0, 1272, 720)


def test_unknown_space_mode_is_a_clear_error() -> None:
    with pytest.raises(BadInputError, match="unknown space_mode 'fit'"):
        standardize_video(indexed_video(2), 24.0, 2, 24.0, (4, 4), space_mode="fit")  # type: ignore[arg-type]


def test_portrait_target_from_landscape_source() -> None:
    frames = np.zeros((2, 60, 80, 3), dtype=np.uint8)
    frames[:, :, 25:55] = 200  # the centred 30 px wide strip a 1:2 portrait crop keeps
    out, _ = standardize_video(frames, 24.0, 2, 24.0, (15, 30))
    assert out.shape == (2, 30, 15, 3)
    assert np.all(out == 200)


def test_shrinking_is_anti_aliased() -> None:
    # columns 255, 0, 0, 0 repeating: INTER_AREA averages to ~64; point sampling would give 0 or 255
    frame = np.zeros((1, 16, 32, 3), dtype=np.uint8)
    frame[:, :, ::4] = 255
    out, _ = standardize_video(frame, 24.0, 1, 24.0, (8, 4))
    assert np.all(np.abs(out.astype(int) - 64) <= 1)


def test_enlarging_interpolates_linearly() -> None:
    frame = np.zeros((1, 2, 2, 3), dtype=np.uint8)
    frame[:, :, 1] = 255
    out, _ = standardize_video(frame, 24.0, 1, 24.0, (8, 8))
    row = out[0, 0, :, 0].astype(int)
    assert row[0] == 0 and row[-1] == 255
    assert np.all(np.diff(row) >= 0) and len(set(row.tolist())) > 3  # a ramp, not a step


def test_depth_uses_nearest_neighbour_and_follows_the_frames() -> None:
    count = 6
    frames = indexed_video(count, 40, 30)
    depth = np.zeros((count, 30, 40), dtype=np.float32)
    depth[:, :, ::2] = 2.0  # alternating columns: unknown (0) next to 2 m
    depth[:, 0, 0] = 1.0 + np.arange(count)  # depth encodes the frame index too
    out_frames, out_depth = standardize_video(frames, 10.0, 11, 24.0, (13, 9), "stretch", depth)
    assert out_depth is not None and out_depth.dtype == np.float32 and out_depth.shape == (11, 9, 13)
    assert set(np.unique(out_depth).tolist()) <= {0.0, 2.0} | set((1.0 + np.arange(count)).tolist())
    assert shown_index(out_frames) == [round_half_up(Fraction(i * (count - 1), 10)) for i in range(11)]
    full, full_depth = standardize_video(frames, 10.0, 11, 24.0, (40, 30), "stretch", depth)
    assert full_depth is not None
    assert [int(d) - 1 for d in full_depth[:, 0, 0]] == shown_index(full)


def test_no_depth_in_no_depth_out() -> None:
    frames, depth = standardize_video(indexed_video(3), 24.0, 5, 24.0, (4, 4))
    assert depth is None and frames.shape == (5, 4, 4, 3) and frames.dtype == np.uint8


# --- bad arguments ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(num_frames=0), "num_frames"),
        (dict(num_frames=2.5), "num_frames"),
        (dict(fps=0.0), "fps"),
        (dict(fps=float("inf")), "fps"),
        (dict(size=(0, 4)), "size"),
        (dict(time_mode="slow_motion"), "time_mode"),
        (dict(frames=np.zeros((3, 6, 8, 3), dtype=np.float32)), "uint8"),
        (dict(frames=np.zeros((6, 8, 3), dtype=np.uint8)), r"\(T, H, W, 3\)"),
        (dict(frames=np.zeros((0, 6, 8, 3), dtype=np.uint8)), r"T >= 1"),
        (dict(depth=np.zeros((3, 6, 7), dtype=np.float32)), "depth"),
    ],
)
def test_bad_arguments_raise_bad_input(kwargs: dict, match: str) -> None:
    args = dict(frames=indexed_video(3), source_fps=24.0, num_frames=4, fps=24.0, size=(8, 6)) | kwargs
    with pytest.raises(BadInputError, match=match):
        standardize_video(**args)


def test_importing_the_module_does_not_import_opencv() -> None:
    code = "import sys, caster_core.standardize; sys.exit('cv2' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
