"""Depth sidecar files ``<stem>.depth.npz``: the stored form of a video's depth.

In memory, depth is ``float32 (T, H, W)``, 0 where unknown: metres for *metric* depth, or a
*relative* estimate (correct up to an unknown affine map, any positive range). On disk each
pixel is a ``uint16`` *code*, in an ``.npz`` archive (deflate, level 1) that ``numpy.load``
opens:

- metric: millimetres, ``round(1000 * depth)``; 0 = unknown, a known depth under 0.5 mm is 1 mm
  (it stays known), one over 65.535 m is clipped to 65535 mm. Read back within 0.5 mm below
  that limit.
- relative: the ``float16`` bits of ``depth / scale``, ``scale`` the power of two at or above
  the largest known value, so any positive range fits; 0 = unknown, and a known value too
  small for float16 is the smallest float16 (it stays known). Read back within float16
  precision (relative 2**-11).

What :func:`save_depth` writes (``<u>`` is ``mm`` for metric, ``f16`` for relative):

- ``kind``: ``"metric"`` or ``"relative"``; ``scale`` (relative only);
- ``first_<u>``: ``uint16 (H, W)``, the codes of frame 0;
- ``changed``: ``uint8 (T - 1, ceil(H * W / 8))``, per frame ``t > 0`` the pixels (row-major,
  ``numpy.packbits``) whose code differs from frame ``t - 1``;
- ``values_<u>``: ``uint16 (N,)``, for those pixels, frame after frame, the new code minus the
  old one (modulo 2**16: decoding adds them up).

A still background therefore costs nothing after frame 0. Also read: ``depth_mm`` (``uint16
(T, H, W)`` mm) or ``depth_f16`` (``float16 (T, H, W)``) written by hand, and a ``float32``
array ``depth`` (what caster wrote before, and what a user may write with
``numpy.savez(path, depth=array)``), as it is. Non-finite and negative values are unknown (0).

Which form a writer uses is explicit: metric only when the caller says the depth is metric.
For a video that is its provenance (:func:`kind_of`: ``provenance["depth"] == "metric"``);
for a depth estimator its ``depth_kind`` attribute. Anything else is stored as relative.
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.pipeline.rundir import atomic_path

__all__ = [
    "DepthKind", "KINDS", "DEPTH_KEYS", "MAX_MM", "kind_of",
    "encode_depth", "decode_depth", "save_depth", "load_depth", "read_depth",
]

DepthKind = Literal["metric", "relative"]
KINDS: tuple[DepthKind, ...] = ("metric", "relative")
DEPTH_KEYS = ("first_mm", "first_f16", "depth_mm", "depth_f16", "depth")
"""The arrays that say a file holds depth, one of them: the two stored forms, the two dense
hand-written ones, the float32 one."""
MAX_MM = 65535
"""The largest storable metric depth, in mm (65.535 m); deeper known depth is clipped to it."""

_COMPRESS_LEVEL = 1  # level 6 took 1.3-3x as long for files 12-23 % smaller
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed member times: the same depth gives the same bytes


def kind_of(provenance: Mapping[str, Any]) -> DepthKind:
    """``"metric"`` when a video's provenance says its depth is metric (``depth: metric``, as the
    ``scripted`` and ``files`` generators write), else ``"relative"``."""
    return "metric" if provenance.get("depth") == "metric" else "relative"


def _check_kind(kind: str) -> DepthKind:
    if kind not in KINDS:
        raise ValueError(f"depth kind must be one of {KINDS}, got {kind!r}")
    return cast(DepthKind, kind)


def _known(values: NDArray[np.float32]) -> NDArray[np.bool_]:
    with np.errstate(invalid="ignore"):
        return (values > 0) & np.isfinite(values)  # NaN compares False


def _millimetres(values: NDArray[np.float32]) -> NDArray[np.uint16]:
    with np.errstate(over="ignore", invalid="ignore"):
        mm = np.rint(values * np.float32(1000.0))
        np.clip(mm, 1.0, float(MAX_MM), out=mm)
    mm[~_known(values)] = 0.0
    return mm.astype(np.uint16)


def _float16_bits(values: NDArray[np.float32], scale: float) -> NDArray[np.uint16]:
    known = _known(values)
    scaled = values / np.float32(scale)
    scaled[~known] = 0.0
    bits = scaled.astype(np.float16).view(np.uint16)
    bits[known & (bits == 0)] = 1  # underflowed to 0: the smallest float16 keeps it known
    return bits


def _changes(depth: NDArray[np.float32]) -> Iterator[tuple[int, NDArray[np.bool_] | None]]:
    """``(t, pixels of frame t that differ from frame t - 1)``, ``None`` (all) for frame 0."""
    if depth.shape[0]:
        yield 0, None
    for t in range(1, depth.shape[0]):
        yield t, depth[t] != depth[t - 1]


def _peak(depth: NDArray[np.float32]) -> float:
    """The largest known value of ``depth`` (0 when none is known)."""
    peak = 0.0
    for t, changed in _changes(depth):
        values = depth[t] if changed is None else depth[t][changed]
        peak = max(peak, float(np.max(values, where=_known(values), initial=0.0)))
    return peak


def encode_depth(depth: NDArray[np.floating], kind: DepthKind) -> dict[str, NDArray[Any]]:
    """The arrays of the stored form of ``depth`` ``(T, H, W)`` (``(H, W)`` is one frame), as
    the module describes. Only the pixels that differ from the frame before are coded."""
    kind = _check_kind(kind)
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 2:
        d = d[None]
    if d.ndim != 3 or d.shape[0] < 1:
        raise ValueError(f"depth must be (T, H, W) with T >= 1, got {d.shape}")
    arrays: dict[str, NDArray[Any]] = {"kind": np.array(kind)}
    if kind == "metric":
        unit = "mm"

        def code(values: NDArray[np.float32]) -> NDArray[np.uint16]:
            return _millimetres(values)
    else:
        peak = _peak(d)
        exponent = min(max(math.ceil(math.log2(peak)), -126), 127) if peak > 0 else 0
        scale = 2.0 ** exponent  # a power of two: dividing by it is exact
        arrays["scale"] = np.array(scale, dtype=np.float64)
        unit = "f16"

        def code(values: NDArray[np.float32]) -> NDArray[np.uint16]:
            return _float16_bits(values, scale)
    T, H, W = d.shape
    codes = code(d[0]).reshape(-1)  # the codes of the frame before, updated in place
    arrays[f"first_{unit}"] = codes.reshape(H, W).copy()
    changed_bits = np.zeros((T - 1, (H * W + 7) // 8), np.uint8)
    values: list[NDArray[np.uint16]] = []
    mask = np.zeros(H * W, bool)
    for t, changed in _changes(d):
        if changed is None or not changed.any():
            continue
        pixels = np.flatnonzero(changed)
        new = code(d[t].reshape(-1)[pixels])
        differs = new != codes[pixels]  # a change below the code's step leaves the code as it is
        pixels, new = pixels[differs], new[differs]
        if pixels.size:
            values.append(new - codes[pixels])  # modulo 2**16: small where depth changes little
            codes[pixels] = new
            mask[pixels] = True
            changed_bits[t - 1] = np.packbits(mask)
            mask[pixels] = False
    arrays["changed"] = changed_bits
    arrays[f"values_{unit}"] = np.concatenate(values) if values else np.zeros(0, np.uint16)
    return arrays


def _codes_to_depth(codes: NDArray[np.uint16], kind: DepthKind, scale: np.float32, out: NDArray[np.float32]) -> None:
    if kind == "metric":
        np.multiply(codes, np.float32(0.001), out=out)
    else:
        np.multiply(codes.view(np.float16), scale, out=out)


def _uint16(arrays: Mapping[str, Any], name: str, ndim: int, dtypes: tuple[Any, ...] = (np.uint16,)) -> NDArray[np.uint16]:
    stored = np.asarray(arrays[name])
    if stored.ndim != ndim or stored.dtype not in dtypes:
        raise BadInputError(f"depth array {name!r} is {stored.dtype} {stored.shape}, not uint16 with {ndim} axes")
    return stored.view(np.uint16)


def decode_depth(arrays: Mapping[str, Any]) -> tuple[NDArray[np.float32], DepthKind | None]:
    """``float32`` depth and its kind from the arrays of a depth file (``None`` for a ``float32``
    ``depth`` array, which says nothing of its kind). Raises BadInputError when none of
    :data:`DEPTH_KEYS` is there or the arrays do not fit together."""
    keys = set(arrays.keys())
    scale = np.float32(float(arrays["scale"]) if "scale" in keys else 1.0)
    for unit, kind in (("mm", "metric"), ("f16", "relative")):
        if f"first_{unit}" in keys:
            first = _uint16(arrays, f"first_{unit}", 2)
            bits = np.asarray(arrays["changed"], dtype=np.uint8)
            values = _uint16(arrays, f"values_{unit}", 1)
            H, W = first.shape
            if bits.ndim != 2 or bits.shape[1] != (H * W + 7) // 8:
                raise BadInputError(f"depth array 'changed' is {bits.shape}, not (T - 1, {(H * W + 7) // 8}) for {H}x{W} frames")
            depth = np.empty((bits.shape[0] + 1, H, W), np.float32)
            codes = first.reshape(-1).copy()
            used = 0
            for t in range(depth.shape[0]):
                if t > 0 and bits[t - 1].any():
                    mask = np.unpackbits(bits[t - 1], count=H * W).view(bool)
                    count = int(np.count_nonzero(mask))
                    if used + count > values.size:
                        raise BadInputError(f"depth array 'values_{unit}' ends at frame {t}: the file is cut short")
                    codes[mask] += values[used:used + count]  # modulo 2**16
                    used += count
                _codes_to_depth(codes.reshape(H, W), kind, scale, depth[t])
            return depth, kind
        if f"depth_{unit}" in keys:  # dense codes, one (H, W) per frame
            dense = _uint16(arrays, f"depth_{unit}", 3, (np.uint16,) if unit == "mm" else (np.uint16, np.float16))
            depth = np.empty(dense.shape, np.float32)
            for t in range(dense.shape[0]):
                _codes_to_depth(dense[t], kind, scale, depth[t])
            return depth, kind
    if "depth" in keys:
        return np.asarray(arrays["depth"], dtype=np.float32), None
    raise BadInputError(
        f"no depth array in the file (it has {sorted(keys)}; expected one of {', '.join(DEPTH_KEYS)})",
        "write depth with caster_core.depthfile.save_depth, or numpy.savez(path, depth=float32 array in m)",
    )


def save_depth(path: Path, depth: NDArray[np.floating], kind: DepthKind) -> None:
    """Write ``depth`` ``(T, H, W)`` to ``path`` atomically in its stored form (see the module)."""
    arrays = encode_depth(depth, kind)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", allowZip64=True) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getbuffer(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=_COMPRESS_LEVEL)


def read_depth(path: Path) -> tuple[NDArray[np.float32], DepthKind | None]:
    """Depth ``float32`` and its kind (``None`` for a legacy ``depth`` array) from ``path``."""
    with np.load(path, allow_pickle=False) as data:
        return decode_depth(data)


def load_depth(path: Path) -> NDArray[np.float32]:
    """Depth ``float32`` from ``path``, in any of the forms the module describes."""
    return read_depth(path)[0]
