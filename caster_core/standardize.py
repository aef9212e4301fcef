"""Bring any video onto the pipeline's clock and image size.

Every VideoGenerator returns exactly ``num_frames`` frames at ``fps`` and the observation's size.
Videos from files or from a video model rarely come that way; :func:`standardize_video` resamples
them, first in time, then in space.

Time (``time_mode``), for a source of ``N`` frames at ``source_fps`` and ``M = num_frames``
output frames at ``fps``:

- ``"stretch"``: the whole source clip is mapped onto the requested duration, first frame onto
  first frame and last onto last: output frame ``i`` shows source position
  ``i * (N - 1) / (M - 1)`` (0 when ``M == 1``). The motion keeps its shape but is played
  faster or slower; ``source_fps`` is not used.
- ``"real_time"``: output frame ``i`` shows the source at ``t = i / fps`` seconds, i.e. source
  position ``t * source_fps``; past the end of the source the last frame is held. Speeds are
  preserved; a source shorter than ``M / fps`` ends in a still, a longer one is cut.

A fractional source position takes the nearest source frame (halves round up). Nearest-frame
sampling is chosen over blending two neighbouring frames because a blend of a moving hand or
object is a double-exposed ghost that no real camera sees and that trackers and segmenters
mistake for two objects; every output frame is a real frame, RGB and depth stay consistent, and
the timing error is at most half a source frame period.

Space (``space_mode``), for a ``W_s x H_s`` source and a ``size = (W, H)`` target:

- ``"crop"``: the largest centred window of the target aspect ratio is cropped (width or height
  trimmed equally on both sides, the crop width or height rounded to whole pixels), then resized
  to ``W x H``. Right when the source was made from a centre crop of the picture (the diffusers
  generators condition their model on one).
- ``"stretch"``: the whole source is resized to ``W x H``, each axis by its own factor. Right
  for a video that an image-to-video model made from the picture resized to its own size (an
  848 x 480 picture generated at 1280 x 720: a crop would shift the image edges by about 3 px).

The resize uses ``cv2.INTER_AREA`` when it shrinks the image (anti-aliased) and
``cv2.INTER_LINEAR`` when it enlarges it (by pixel count).
Depth gets the same crop and ``cv2.INTER_NEAREST``, so no pixel mixes two surfaces into a depth
that exists in neither and unknown depth (0) never bleeds into valid depth.

OpenCV is imported inside the functions so that importing this module stays light.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError

__all__ = ["SPACE_MODES", "TIME_MODES", "SpaceMode", "TimeMode", "center_crop_box", "check_clock", "source_box",
           "source_indices", "standardize_video"]

TimeMode = Literal["stretch", "real_time"]
TIME_MODES: tuple[str, ...] = get_args(TimeMode)
SpaceMode = Literal["crop", "stretch"]
SPACE_MODES: tuple[str, ...] = get_args(SpaceMode)


def check_clock(num_frames: int, fps: float) -> None:
    """Raise :class:`BadInputError` unless ``num_frames`` is an integer >= 1 and ``fps`` a
    finite number > 0 (a VideoGenerator's request)."""
    if isinstance(num_frames, bool) or not isinstance(num_frames, (int, np.integer)) or num_frames < 1:
        raise BadInputError(
            f"num_frames must be a whole number >= 1, got {num_frames!r}",
            "the pipeline clock sets it (clock.num_frames, default 121)",
        )
    if not (isinstance(fps, (int, float, np.number)) and math.isfinite(fps) and fps > 0):
        raise BadInputError(
            f"fps must be a finite number > 0, got {fps!r}", "the pipeline clock sets it (clock.fps, default 24)"
        )


def source_indices(
    source_count: int, source_fps: float, num_frames: int, fps: float, time_mode: TimeMode = "stretch"
) -> NDArray[np.int64]:
    """Which source frame each output frame shows: ``int64 (num_frames,)`` in ``[0, source_count)``.

    ``source_count`` frames at ``source_fps`` (used only by ``"real_time"``) are resampled to
    ``num_frames`` at ``fps`` by nearest frame, as the module docstring defines.
    """
    check_clock(num_frames, fps)
    if source_count < 1:
        raise BadInputError("the source video has no frames", "is the file empty or truncated?")
    if time_mode == "stretch":
        if num_frames == 1:
            return np.zeros(1, dtype=np.int64)
        # round(i * (N - 1) / (M - 1)) with halves up, in exact integer arithmetic
        i = np.arange(num_frames, dtype=np.int64)
        span = num_frames - 1
        return (2 * i * (source_count - 1) + span) // (2 * span)
    if time_mode == "real_time":
        if not (math.isfinite(source_fps) and source_fps > 0):
            raise BadInputError(
                f"time_mode 'real_time' needs the source frame rate, but it is {source_fps!r}",
                "use time_mode 'stretch', or give the source's frame rate",
            )
        position = np.arange(num_frames, dtype=np.float64) * (float(source_fps) / float(fps))
        # the tiny offset makes exact halves (i * 10 / 20 = 0.5) round up despite float error
        index = np.floor(position + 0.5 + 1e-9).astype(np.int64)
        return np.minimum(index, source_count - 1)
    raise BadInputError(f"unknown time_mode {time_mode!r}", f"use one of: {', '.join(TIME_MODES)}")


def center_crop_box(source_size: tuple[int, int], size: tuple[int, int]) -> tuple[int, int, int, int]:
    """``(x0, y0, width, height)`` of the largest centred window of ``source_size`` ``(W_s, H_s)``
    that has the aspect ratio of ``size`` ``(W, H)``, in source pixels."""
    src_w, src_h = (int(v) for v in source_size)
    dst_w, dst_h = (int(v) for v in size)
    if min(src_w, src_h) < 1 or min(dst_w, dst_h) < 1:
        raise BadInputError(f"image sizes must be positive, got source {source_size} and target {size}")
    if src_w * dst_h > dst_w * src_h:  # source wider than the target: trim the sides
        crop_w = min(src_w, max(1, (src_h * dst_w + dst_h // 2) // dst_h))
        crop_h = src_h
    else:  # source taller (or equal): trim top and bottom
        crop_w = src_w
        crop_h = min(src_h, max(1, (src_w * dst_h + dst_w // 2) // dst_w))
    return (src_w - crop_w) // 2, (src_h - crop_h) // 2, crop_w, crop_h


def source_box(source_size: tuple[int, int], size: tuple[int, int], space_mode: SpaceMode = "crop") -> tuple[int, int, int, int]:
    """``(x0, y0, width, height)`` of the source window that becomes the whole output image:
    :func:`center_crop_box` for ``"crop"``, the whole source for ``"stretch"``."""
    if space_mode == "crop":
        return center_crop_box(source_size, size)
    if space_mode == "stretch":
        center_crop_box(source_size, size)  # the same checks of both sizes
        return 0, 0, int(source_size[0]), int(source_size[1])
    raise BadInputError(f"unknown space_mode {space_mode!r}", f"use one of: {', '.join(SPACE_MODES)}")


def _fit(images: NDArray, box: tuple[int, int, int, int], size: tuple[int, int], interpolation: int | None) -> NDArray:
    """Crop ``images`` ``(T, H_s, W_s[, C])`` to ``box`` and resize each to ``size`` ``(W, H)``;
    ``interpolation=None`` picks INTER_AREA to shrink and INTER_LINEAR to enlarge."""
    import cv2

    x0, y0, w, h = box
    cropped = images[:, y0 : y0 + h, x0 : x0 + w]
    if (w, h) == tuple(size):
        return np.ascontiguousarray(cropped)
    if interpolation is None:
        interpolation = cv2.INTER_AREA if size[0] * size[1] < w * h else cv2.INTER_LINEAR
    out = np.empty((images.shape[0], size[1], size[0], *images.shape[3:]), dtype=images.dtype)
    for k, image in enumerate(cropped):
        out[k] = cv2.resize(np.ascontiguousarray(image), size, interpolation=interpolation)
    return out


def standardize_video(
    frames: NDArray[np.uint8],
    source_fps: float,
    num_frames: int,
    fps: float,
    size: tuple[int, int],
    time_mode: TimeMode = "stretch",
    depth: NDArray[np.float32] | None = None,
    space_mode: SpaceMode = "crop",
) -> tuple[NDArray[np.uint8], NDArray[np.float32] | None]:
    """Resample a video to ``num_frames`` frames at ``fps`` and ``size`` ``(width, height)``.

    ``frames`` ``uint8 (N, H_s, W_s, 3)`` RGB at ``source_fps`` (only ``"real_time"`` uses it);
    ``depth`` optional ``float32 (N, H_s, W_s)`` metres aligned with the frames. Returns
    ``frames`` ``uint8 (num_frames, H, W, 3)`` and ``depth`` ``float32 (num_frames, H, W)`` (or
    ``None``). The rules (time modes, nearest-frame sampling, space modes, interpolation) are in
    the module docstring. Raises :class:`BadInputError` on malformed arguments.
    """
    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[3] != 3 or frames.shape[0] < 1:
        raise BadInputError(f"frames must be uint8 (T, H, W, 3) with T >= 1, got {frames.dtype} {frames.shape}")
    if time_mode not in TIME_MODES:
        raise BadInputError(f"unknown time_mode {time_mode!r}", f"use one of: {', '.join(TIME_MODES)}")
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise BadInputError(f"size must be (width, height), got {size!r}") from None
    if width < 1 or height < 1:
        raise BadInputError(f"size must be positive, got {size!r}")
    if depth is not None:
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != frames.shape[:3]:
            raise BadInputError(f"depth must be (T, H, W) = {frames.shape[:3]} like the frames, got {depth.shape}")
    index = source_indices(frames.shape[0], source_fps, num_frames, fps, time_mode)
    # resize each distinct source frame once, then repeat it where the clock holds it
    unique, inverse = np.unique(index, return_inverse=True)
    box = source_box((frames.shape[2], frames.shape[1]), (width, height), space_mode)
    out_frames = _fit(frames[unique], box, (width, height), None)[inverse]
    out_depth = None
    if depth is not None:
        import cv2

        out_depth = _fit(depth[unique], box, (width, height), cv2.INTER_NEAREST)[inverse]
    return out_frames, out_depth
