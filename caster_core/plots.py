"""Charts of run results as PNG images, drawn with OpenCV (no plotting library needed).

Every chart is returned as a ``uint8 (H, W, 3)`` RGB image on a white background, where
``size`` is ``(W, H)`` in pixels (OpenCV's order); :func:`save_png` writes one atomically.

- :func:`line_chart`: named ``(x, y)`` series with optional shaded bands; NaN leaves a gap.
- :func:`bar_chart`: grouped bars (one group per task, one bar per method) with error bars.
- :func:`reference_plot`: a :class:`~caster_core.types.FeatureReference` over time, with its
  weights in a second panel below.
- :func:`cost_plot`: best cost per iteration of optimizer runs, feasible fraction below.

Colours come from :data:`PALETTE` (Okabe-Ito, safe for colour-blind readers) in order, cycling
after eight series. Tick values are round numbers (1, 2, 2.5 or 5 times a power of ten).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.pipeline.rundir import atomic_path
from caster_core.types import FeatureReference, OptHistory

__all__ = ["PALETTE", "TREE_COLOURS", "bar_chart", "cost_plot", "line_chart", "reference_plot", "save_png", "search_tree_picture"]

Image = NDArray[np.uint8]
RGB = tuple[int, int, int]

PALETTE: tuple[RGB, ...] = (
    (0, 114, 178),  # blue
    (230, 159, 0),  # orange
    (0, 158, 115),  # bluish green
    (213, 94, 0),  # vermillion
    (204, 121, 167),  # reddish purple
    (86, 180, 233),  # sky blue
    (0, 0, 0),  # black
    (240, 228, 66),  # yellow
)
"""Series colours in RGB, in the order they are used."""

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK: RGB = (40, 40, 40)
_GRID: RGB = (228, 228, 228)
_AXIS: RGB = (110, 110, 110)
_PAD = 8
_SHIFT = 4  # sub-pixel bits for antialiased polylines


# ----------------------------------------------------------------------------- scales


@dataclass(frozen=True)
class _Scale:
    """An axis: ``lo``..``hi`` in axis space (log10 of the data when ``log``) and its ticks."""

    lo: float
    hi: float
    log: bool
    ticks: tuple[float, ...]
    labels: tuple[str, ...]

    def unit(self, values: ArrayLike) -> NDArray[np.float64]:
        """Data -> [0, 1] along the axis; NaN where a value cannot be drawn."""
        v = np.asarray(values, dtype=np.float64)
        if self.log:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        v = np.where(np.isfinite(v), v, np.nan)
        return (v - self.lo) / (self.hi - self.lo)


def _nice_step(span: float, target: int = 5) -> float:
    raw = span / target
    magnitude = 10.0 ** math.floor(math.log10(raw))
    return next(m * magnitude for m in (1.0, 2.0, 2.5, 5.0, 10.0) if raw <= m * magnitude * (1 + 1e-9))


def _format_ticks(ticks: NDArray[np.float64], step: float) -> tuple[str, ...]:
    decimals = 0
    while decimals < 6 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1
    if np.max(np.abs(ticks)) >= 1e5 or decimals > 4:
        return tuple(_short(t) for t in ticks)
    return tuple(f"{t + 0.0:.{decimals}f}" for t in ticks)  # + 0.0 turns -0.0 into 0.0


def _short(value: float) -> str:
    return f"{value:.3g}".replace("e+0", "e").replace("e-0", "e-").replace("e+", "e")


def _finite(values: Sequence[ArrayLike]) -> NDArray[np.float64]:
    parts = [np.asarray(v, dtype=np.float64).ravel() for v in values]
    flat = np.concatenate(parts) if parts else np.zeros(0)
    return flat[np.isfinite(flat)]


def _linear_scale(values: Sequence[ArrayLike], *, include: Sequence[float] = ()) -> _Scale:
    """Round bounds around every finite value (and the ``include`` values)."""
    data = np.concatenate([_finite(values), np.asarray(include, dtype=np.float64)])
    lo, hi = (float(data.min()), float(data.max())) if data.size else (0.0, 1.0)
    if hi - lo <= 1e-12 * max(1.0, abs(lo)):
        half = 0.1 * abs(lo) if lo != 0 else 0.5
        lo, hi = lo - half, hi + half
    step = _nice_step(hi - lo)
    first, last = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    ticks = np.arange(first, last + 1) * step
    return _Scale(first * step, last * step, False, tuple(ticks), _format_ticks(ticks, step))


def _log_scale(values: Sequence[ArrayLike]) -> _Scale:
    """Log10 axis over the positive finite values. Ticks: decades when three fit, else 1-2-5
    per decade, else two decades, else 1..9 per decade, else linear ticks."""
    data = _finite(values)
    data = data[data > 0]
    if data.size == 0:
        return _linear_scale(values)
    lo, hi = math.log10(float(data.min())), math.log10(float(data.max()))
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.04 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    for mantissas, enough in (((1.0,), 3), ((1.0, 2.0, 5.0), 3), ((1.0,), 2), (tuple(float(m) for m in range(1, 10)), 2)):
        ticks = [m * 10.0**e for e in range(math.floor(lo), math.ceil(hi) + 1) for m in mantissas]
        ticks = [t for t in ticks if lo <= math.log10(t) <= hi]
        if len(ticks) >= enough:
            if len(ticks) > 9:
                ticks = ticks[:: math.ceil(len(ticks) / 7)]
            wide = min(ticks) < 1e-3 or max(ticks) >= 1e5
            labels = tuple(f"{t:.0e}".replace("e+0", "e").replace("e-0", "e-").replace("e+", "e") if wide else _short(t) for t in ticks)
            return _Scale(lo, hi, True, tuple(ticks), labels)
    step = _nice_step(10**hi - 10**lo, 4)
    ticks = [t for t in np.arange(math.ceil(10**lo / step), math.floor(10**hi / step) + 1) * step if t > 0]
    return _Scale(lo, hi, True, tuple(ticks), _format_ticks(np.asarray(ticks), step))


def _percent_scale() -> _Scale:
    ticks = tuple(np.linspace(0.0, 1.0, 6))
    return _Scale(0.0, 1.0, False, ticks, tuple(f"{round(t * 100)}%" for t in ticks))


# ------------------------------------------------------------------------------- text


def _fonts(width: int) -> dict[str, float]:
    s = float(np.clip(width / 800, 0.8, 1.6))
    return {"tick": 0.42 * s, "label": 0.5 * s, "title": 0.6 * s}


def _text_size(text: str, scale: float) -> tuple[int, int]:
    (w, h), baseline = cv2.getTextSize(text, _FONT, scale, 1)
    return w, h + baseline


def _put(img: Image, text: str, x: float, y: float, scale: float, *, align: str = "left", colour: RGB = _INK) -> None:
    """Text whose vertical middle is at ``y``; ``align`` left/center/right at ``x``."""
    (w, h), _ = cv2.getTextSize(text, _FONT, scale, 1)
    dx = {"left": 0, "center": -w / 2, "right": -w}[align]
    cv2.putText(img, text, (round(x + dx), round(y + h / 2)), _FONT, scale, colour, 1, cv2.LINE_AA)


def _put_vertical(img: Image, text: str, x: float, y: float, scale: float, *, anchor: str = "center") -> None:
    """Text reading bottom to top, centred on ``x``; its middle (``anchor="center"``) or its end
    (``anchor="top"``) at ``y``."""
    (w, h), baseline = cv2.getTextSize(text, _FONT, scale, 1)
    mask = np.zeros((h + baseline + 2, w + 2), np.uint8)
    cv2.putText(mask, text, (1, h + 1), _FONT, scale, 255, 1, cv2.LINE_AA)
    mask = np.rot90(mask)
    mh, mw = mask.shape
    top = round(y - mh / 2) if anchor == "center" else round(y)
    left = round(x - mw / 2)
    y0, x0 = max(top, 0), max(left, 0)
    y1, x1 = min(top + mh, img.shape[0]), min(left + mw, img.shape[1])
    if y1 <= y0 or x1 <= x0:
        return
    alpha = mask[y0 - top : y1 - top, x0 - left : x1 - left, None].astype(np.float32) / 255.0
    region = img[y0:y1, x0:x1].astype(np.float32)
    img[y0:y1, x0:x1] = np.round(region * (1 - alpha) + np.asarray(_INK, np.float32) * alpha).astype(np.uint8)


def _fit(text: str, scale: float, max_width: float) -> str:
    """``text``, its middle replaced by ".." until it is at most ``max_width`` pixels wide
    (start and end are kept, as task names often differ at either)."""
    if _text_size(text, scale)[0] <= max_width:
        return text
    for keep in range(len(text) - 1, 0, -1):
        short = f"{text[: (keep + 1) // 2]}..{text[len(text) - keep // 2:]}"
        if _text_size(short, scale)[0] <= max_width:
            return short
    return text[:1] + ".."


# ----------------------------------------------------------------------------- panels


@dataclass(frozen=True)
class _Line:
    name: str
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    colour: RGB
    band: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None


@dataclass(frozen=True)
class _Panel:
    lines: tuple[_Line, ...]
    xs: _Scale
    ys: _Scale
    title: str = ""
    x_label: str = ""
    y_label: str = ""
    legend: bool = True


def _runs(ok: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True values."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _pixels(box: tuple[int, int, int, int], xs: _Scale, ys: _Scale, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
    """Data points -> ``(N, 2)`` pixel coordinates in ``box``; NaN rows where undrawable."""
    x0, y0, x1, y1 = box
    u, v = xs.unit(x), ys.unit(y)
    return np.stack([x0 + np.clip(u, 0, 1) * (x1 - x0), y1 - np.clip(v, 0, 1) * (y1 - y0)], axis=-1)


def _fixed(points: NDArray[np.float64]) -> NDArray[np.int32]:
    return np.round(points * (1 << _SHIFT)).astype(np.int32)


def _draw_band(img: Image, box: tuple[int, int, int, int], p: _Panel, line: _Line) -> None:
    assert line.band is not None
    bx, low, high = line.band
    top, bottom = _pixels(box, p.xs, p.ys, bx, high), _pixels(box, p.xs, p.ys, bx, low)
    ok = np.isfinite(top).all(axis=1) & np.isfinite(bottom).all(axis=1)
    polygons = [_fixed(np.concatenate([top[a:b], bottom[a:b][::-1]])) for a, b in _runs(ok) if b - a >= 2]
    if polygons:
        overlay = img.copy()
        cv2.fillPoly(overlay, polygons, line.colour, cv2.LINE_AA, _SHIFT)
        cv2.addWeighted(overlay, 0.22, img, 0.78, 0.0, dst=img)


def _draw_line(img: Image, box: tuple[int, int, int, int], p: _Panel, line: _Line) -> None:
    points = _pixels(box, p.xs, p.ys, line.x, line.y)
    ok = np.isfinite(points).all(axis=1)
    for a, b in _runs(ok):
        if b - a == 1:
            cv2.circle(img, _fixed(points[a]).tolist(), 3 << _SHIFT, line.colour, -1, cv2.LINE_AA, _SHIFT)
        else:
            cv2.polylines(img, [_fixed(points[a:b])], False, line.colour, 2, cv2.LINE_AA, _SHIFT)


def _left_margin(ys: _Scale, y_label: str, fonts: Mapping[str, float]) -> int:
    ticks = max((_text_size(t, fonts["tick"])[0] for t in ys.labels), default=0)
    label = _text_size("Ag", fonts["label"])[1] + _PAD if y_label else 0
    return _PAD + label + ticks + 10


def _legend_width(names: Sequence[str], fonts: Mapping[str, float], width: int) -> int:
    widest = max((_text_size(n, fonts["label"])[0] for n in names), default=0)
    return int(min(widest + 48, 0.3 * width))


def _legend(img: Image, x: int, y: int, width: int, entries: Sequence[tuple[str, RGB]], fonts: Mapping[str, float], *, box: bool) -> None:
    """One row per entry from ``(x, y)`` down: a line (or a filled square) and the name."""
    row = round(2.0 * _text_size("Ag", fonts["label"])[1])
    for i, (name, colour) in enumerate(entries):
        cy = y + row // 2 + i * row
        if box:
            cv2.rectangle(img, (x, cy - 6), (x + 12, cy + 6), colour, -1)
        else:
            cv2.line(img, (x, cy), (x + 22, cy), colour, 2, cv2.LINE_AA)
        _put(img, _fit(name, fonts["label"], width - 34), x + 30, cy, fonts["label"])


def _frame(img: Image, box: tuple[int, int, int, int], xs: _Scale | None, ys: _Scale, fonts: Mapping[str, float]) -> None:
    """Grid at the ticks, tick labels left of (and, with ``xs``, under) ``box``, and its border."""
    x0, y0, x1, y1 = box
    for t, label in zip(ys.ticks, ys.labels):
        py = round(y1 - float(ys.unit(t)) * (y1 - y0))
        cv2.line(img, (x0, py), (x1, py), _GRID, 1)
        cv2.line(img, (x0 - 4, py), (x0, py), _AXIS, 1)
        _put(img, label, x0 - 7, py, fonts["tick"], align="right")
    if xs is not None:
        tick_h = _text_size("0", fonts["tick"])[1]
        for t, label in zip(xs.ticks, xs.labels):
            px = round(x0 + float(xs.unit(t)) * (x1 - x0))
            cv2.line(img, (px, y0), (px, y1), _GRID, 1)
            cv2.line(img, (px, y1), (px, y1 + 4), _AXIS, 1)
            _put(img, label, px, y1 + 8 + tick_h / 2, fonts["tick"], align="center")
    cv2.rectangle(img, (x0, y0), (x1, y1), _AXIS, 1)


def _draw_panel(img: Image, region: tuple[int, int, int, int], left: int, right: int, p: _Panel, fonts: Mapping[str, float]) -> None:
    rx0, ry0, rx1, ry1 = region
    title_h, label_h, tick_h = (_text_size("Ag", fonts[k])[1] for k in ("title", "label", "tick"))
    top = ry0 + (title_h + 2 * _PAD if p.title else 2 * _PAD)
    bottom = ry1 - (tick_h + 12) - (label_h + _PAD if p.x_label else 0) - _PAD
    box = (rx0 + left, top, rx1 - right, bottom)
    if box[2] - box[0] < 40 or box[3] - box[1] < 30:
        raise BadInputError(f"image size {rx1 - rx0}x{ry1 - ry0} is too small for a chart with these labels")
    _frame(img, box, p.xs, p.ys, fonts)
    for line in p.lines:
        if line.band is not None:
            _draw_band(img, box, p, line)
    for line in p.lines:
        _draw_line(img, box, p, line)
    if p.title:
        _put(img, p.title, (box[0] + box[2]) / 2, ry0 + _PAD + title_h / 2, fonts["title"], align="center")
    if p.x_label:
        _put(img, p.x_label, (box[0] + box[2]) / 2, bottom + tick_h + 12 + label_h / 2, fonts["label"], align="center")
    if p.y_label:
        _put_vertical(img, _fit(p.y_label, fonts["label"], box[3] - box[1]), rx0 + _PAD + label_h / 2, (top + bottom) / 2, fonts["label"])
    if p.legend:
        _legend(img, box[2] + 14, top, right - 14, [(ln.name, ln.colour) for ln in p.lines], fonts, box=False)


def _figure(size: tuple[int, int], panels: Sequence[_Panel], fractions: Sequence[float]) -> Image:
    """Panels stacked top to bottom on one white ``(H, W, 3)`` image, axes aligned."""
    width, height = _check_size(size)
    fonts = _fonts(width)
    img = np.full((height, width, 3), 255, np.uint8)
    left = max(_left_margin(p.ys, p.y_label, fonts) for p in panels)
    right = 14 + max((_legend_width([ln.name for ln in p.lines], fonts, width) for p in panels if p.legend), default=0)
    edges = np.round(np.cumsum([0.0, *fractions]) / sum(fractions) * height).astype(int)
    for p, y0, y1 in zip(panels, edges[:-1], edges[1:]):
        _draw_panel(img, (0, int(y0), width, int(y1)), left, right, p, fonts)
    return img


# ---------------------------------------------------------------------------- checks


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    try:
        width, height = (int(s) for s in size)
    except (TypeError, ValueError):
        raise BadInputError(f"size must be (width, height) in pixels, got {size!r}") from None
    if width < 200 or height < 120:
        raise BadInputError(f"size must be at least 200x120 pixels, got {width}x{height}")
    return width, height


def _vector(value: Any, what: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(f"{what} must be numbers") from None
    if array.ndim != 1:
        raise BadInputError(f"{what} must be one-dimensional (N,), got shape {array.shape}")
    return array


def _series(series: Sequence[tuple[str, ArrayLike, ArrayLike]] | Mapping[str, tuple[ArrayLike, ArrayLike]]) -> list[tuple[str, NDArray[np.float64], NDArray[np.float64]]]:
    entries = [(name, *xy) for name, xy in series.items()] if isinstance(series, Mapping) else list(series)
    if not entries:
        raise BadInputError("a line chart needs at least one series")
    out = []
    for i, entry in enumerate(entries):
        if len(entry) != 3:
            raise BadInputError(f"series[{i}] must be (name, x, y), got {len(entry)} items")
        name, x, y = str(entry[0]), _vector(entry[1], f"series {entry[0]!r} x"), _vector(entry[2], f"series {entry[0]!r} y")
        if x.shape != y.shape:
            raise BadInputError(f"series {name!r}: x has {x.size} values but y has {y.size}")
        out.append((name, x, y))
    names = [name for name, _, _ in out]
    if len(set(names)) != len(names):
        raise BadInputError(f"series names must be distinct, got {names}")
    return out


def _bands(bands: Mapping[str, tuple[ArrayLike, ArrayLike, ArrayLike]] | None, names: Sequence[str]) -> dict[str, tuple[NDArray[np.float64], ...]]:
    out = {}
    for name, band in (bands or {}).items():
        if name not in names:
            raise BadInputError(f"band {name!r} names no series; series are {list(names)}")
        if len(band) != 3:
            raise BadInputError(f"band {name!r} must be (x, low, high)")
        x, low, high = (_vector(b, f"band {name!r} {part}") for b, part in zip(band, ("x", "low", "high")))
        if not x.shape == low.shape == high.shape:
            raise BadInputError(f"band {name!r}: x, low and high have {x.size}, {low.size} and {high.size} values; they must match")
        out[name] = (x, low, high)
    return out


# -------------------------------------------------------------------------- public API


def line_chart(
    series: Sequence[tuple[str, ArrayLike, ArrayLike]] | Mapping[str, tuple[ArrayLike, ArrayLike]],
    *,
    title: str,
    x_label: str,
    y_label: str,
    size: tuple[int, int] = (800, 450),
    bands: Mapping[str, tuple[ArrayLike, ArrayLike, ArrayLike]] | None = None,
    log_y: bool = False,
    y_include: Sequence[float] = (),
) -> Image:
    """A line chart, ``uint8 (H, W, 3)`` RGB with ``(W, H) = size``.

    ``series`` is a list of ``(name, x (N,), y (N,))`` (or a mapping name -> ``(x, y)``); each
    gets the next :data:`PALETTE` colour and a legend row. NaN (and, with ``log_y``, values
    <= 0) leave gaps. ``bands`` maps a series name to ``(x (N,), low (N,), high (N,))``, shaded
    under that series' line in its colour. ``y_include``: values the linear y axis must span (for
    example ``(0, 1)`` for a rate). Raises :class:`BadInputError` on mismatched lengths.
    """
    entries = _series(series)
    band = _bands(bands, [name for name, _, _ in entries])
    lines = tuple(_Line(name, x, y, PALETTE[i % len(PALETTE)], band.get(name)) for i, (name, x, y) in enumerate(entries))
    xs = _linear_scale([ln.x for ln in lines] + [b[0] for b in band.values()])
    y_values = [ln.y for ln in lines] + [v for b in band.values() for v in b[1:]]
    ys = _log_scale(y_values) if log_y else _linear_scale(y_values, include=y_include)
    return _figure(size, [_Panel(lines, xs, ys, title, x_label, y_label)], [1.0])


def bar_chart(
    groups: Sequence[str],
    series_names: Sequence[str],
    values: ArrayLike,
    errors: ArrayLike | None = None,
    *,
    title: str,
    y_label: str,
    size: tuple[int, int] = (1000, 500),
) -> Image:
    """Grouped bars, ``uint8 (H, W, 3)`` RGB with ``(W, H) = size``.

    ``values`` is ``(G, S)``: one group of bars per name in ``groups`` (G, e.g. tasks), one bar
    per name in ``series_names`` (S, e.g. methods) in :data:`PALETTE` order. ``errors``
    ``(G, S)`` (e.g. standard errors) draws error bars at value +- error. When every value lies
    in [0, 1] the axis is 0..100 %; otherwise it is a plain axis through 0. A NaN value draws
    no bar. Group labels that do not fit side by side are turned upright and shortened.
    """
    groups, series_names = [str(g) for g in groups], [str(s) for s in series_names]
    shape = (len(groups), len(series_names))
    if 0 in shape:
        raise BadInputError("a bar chart needs at least one group and one series")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != shape:
        raise BadInputError(f"values must be (groups, series) = {shape}, got {v.shape}")
    e = np.zeros(shape) if errors is None else np.asarray(errors, dtype=np.float64)
    if e.shape != shape:
        raise BadInputError(f"errors must be (groups, series) = {shape}, got {e.shape}")
    e = np.where(np.isfinite(e), np.abs(e), 0.0)
    finite = v[np.isfinite(v)]
    percent = bool(np.all((finite >= 0) & (finite <= 1)))
    ys = _percent_scale() if percent else _linear_scale([v - e, v + e], include=[0.0])

    width, height = _check_size(size)
    fonts = _fonts(width)
    img = np.full((height, width, 3), 255, np.uint8)
    title_h, label_h, tick_h = (_text_size("Ag", fonts[k])[1] for k in ("title", "label", "tick"))
    left = _left_margin(ys, y_label, fonts)
    right = 14 + _legend_width(series_names, fonts, width)
    top = title_h + 2 * _PAD
    group_w = (width - left - right) / len(groups)
    upright = max(_text_size(g, fonts["tick"])[0] for g in groups) > 0.92 * group_w
    if upright:
        room = min(max(_text_size(g, fonts["tick"])[0] for g in groups), 0.3 * height)
        labels = [_fit(g, fonts["tick"], room) for g in groups]
        bottom = height - int(room) - 3 * _PAD
    else:
        labels = groups
        bottom = height - tick_h - 3 * _PAD
    box = (left, top, width - right, bottom)
    if group_w < 3 * len(series_names) or bottom - top < 30:
        raise BadInputError(f"image size {width}x{height} is too small for {len(groups)} groups of {len(series_names)} bars")
    _frame(img, box, None, ys, fonts)

    def py(value: float) -> int:
        return round(bottom - float(np.clip(ys.unit(value), 0, 1)) * (bottom - top))

    base = py(0.0)
    bar_w = 0.8 * group_w / len(series_names)
    for g in range(len(groups)):
        gx = left + g * group_w
        for s in range(len(series_names)):
            if not np.isfinite(v[g, s]):
                continue
            xa = round(gx + 0.1 * group_w + s * bar_w)
            xb = max(xa, round(gx + 0.1 * group_w + (s + 1) * bar_w) - 2)
            cv2.rectangle(img, (xa, py(v[g, s])), (xb, base), PALETTE[s % len(PALETTE)], -1)
            if e[g, s] > 0:
                xc, cap = (xa + xb) // 2, max(2, round(0.25 * bar_w))
                ya, yb = py(v[g, s] - e[g, s]), py(v[g, s] + e[g, s])
                cv2.line(img, (xc, ya), (xc, yb), _INK, 1, cv2.LINE_AA)
                for yy in (ya, yb):
                    cv2.line(img, (xc - cap, yy), (xc + cap, yy), _INK, 1, cv2.LINE_AA)
        xc = gx + group_w / 2
        cv2.line(img, (round(xc), bottom), (round(xc), bottom + 4), _AXIS, 1)
        if upright:
            _put_vertical(img, labels[g], xc, bottom + 7, fonts["tick"], anchor="top")
        else:
            _put(img, labels[g], xc, bottom + 8 + tick_h / 2, fonts["tick"], align="center")
    cv2.line(img, (left, base), (width - right, base), _AXIS, 1)
    _put(img, title, (left + width - right) / 2, _PAD + title_h / 2, fonts["title"], align="center")
    if y_label:
        _put_vertical(img, _fit(y_label, fonts["label"], bottom - top), _PAD + label_h / 2, (top + bottom) / 2, fonts["label"])
    _legend(img, width - right + 14, top, right - 14, [(n, PALETTE[i % len(PALETTE)]) for i, n in enumerate(series_names)], fonts, box=True)
    return img


def reference_plot(reference: FeatureReference, times_s: ArrayLike, *, title: str = "feature reference", size: tuple[int, int] = (800, 600)) -> Image:
    """The reference over time, ``uint8 (H, W, 3)`` RGB with ``(W, H) = size``.

    Top panel: each feature column of ``reference.reference`` ``(T, k)`` against ``times_s``
    ``(T,)``, named by ``reference.metadata["columns"]`` when it has k names (else
    ``feature i``). Bottom panel: ``reference.weights`` ``(T,)`` as a shaded band from 0.
    """
    ref, weights = reference.reference, reference.weights
    t = _vector(times_s, "times_s")
    if t.shape[0] != ref.shape[0]:
        raise BadInputError(f"times_s has {t.shape[0]} values but the reference has {ref.shape[0]} time steps")
    columns = list(reference.metadata.get("columns") or [])
    if len(columns) != ref.shape[1]:
        columns = [f"feature {i}" for i in range(ref.shape[1])]
    lines = tuple(_Line(str(name), t, ref[:, i], PALETTE[i % len(PALETTE)]) for i, name in enumerate(columns))
    xs = _linear_scale([t])
    top = _Panel(lines, xs, _linear_scale([ref]), title, "", "feature value")
    weight = _Line("weight", t, weights, _INK, (t, np.zeros_like(weights), weights))
    bottom = _Panel((weight,), xs, _linear_scale([weights], include=[0.0, 1.0]), "", "time [s]", "weight")
    return _figure(size, [top, bottom], [0.66, 0.34])


def cost_plot(histories: Sequence[OptHistory], labels: Sequence[str], *, title: str = "optimization", size: tuple[int, int] = (800, 600)) -> Image:
    """Optimizer progress, ``uint8 (H, W, 3)`` RGB with ``(W, H) = size``.

    Top panel: ``best_cost`` ``(I,)`` per iteration of each run (log axis when every finite
    cost is positive; non-finite costs leave gaps). Bottom panel: ``feasible_fraction`` ``(I,)``
    on a 0..100 % axis. ``labels`` names the runs, one per history.
    """
    histories, labels = list(histories), [str(label) for label in labels]
    if not histories:
        raise BadInputError("cost_plot needs at least one history")
    if len(labels) != len(histories):
        raise BadInputError(f"{len(histories)} histories but {len(labels)} labels; give one label per history")
    if len(set(labels)) != len(labels):
        raise BadInputError(f"labels must be distinct, got {labels}")
    colours = [PALETTE[i % len(PALETTE)] for i in range(len(histories))]
    its = [np.arange(h.num_iterations, dtype=np.float64) for h in histories]
    costs = tuple(_Line(lb, x, h.best_cost, c) for lb, x, h, c in zip(labels, its, histories, colours))
    feasible = tuple(_Line(lb, x, h.feasible_fraction, c) for lb, x, h, c in zip(labels, its, histories, colours))
    finite = _finite([h.best_cost for h in histories])
    ys = _log_scale([finite]) if finite.size and np.all(finite > 0) else _linear_scale([finite])
    xs = _linear_scale(its, include=[0.0])
    top = _Panel(costs, xs, ys, f"{title}: best cost per iteration", "", "best cost")
    bottom = _Panel(feasible, xs, _percent_scale(), "", "iteration", "feasible", legend=False)
    return _figure(size, [top, bottom], [0.62, 0.38])


def masks_picture(rgb: ArrayLike, masks: Mapping[str, ArrayLike], *, names: bool = True) -> Image:
    """The picture ``uint8 (H, W, 3)`` with each mask ``bool (H, W)`` tinted a colour of its
    own (the same colours every time) and, with ``names``, its name written at its centre."""
    picture = np.asarray(rgb, np.float32).copy()
    colours = np.random.default_rng(7).integers(60, 256, size=(max(len(masks), 1), 3))
    for colour, mask in zip(colours, masks.values(), strict=False):
        mask = np.asarray(mask, bool)
        picture[mask] = 0.45 * picture[mask] + 0.55 * colour
    out = picture.astype(np.uint8)
    if names:
        for name, mask in masks.items():
            rows, cols = np.nonzero(np.asarray(mask, bool))
            if len(rows):
                cv2.putText(out, name, (int(cols.mean()) - 4 * len(name), int(rows.mean())), _FONT, 0.45, (255, 255, 255), 1,
                            cv2.LINE_AA)
    return out


TREE_COLOURS: dict[str, RGB] = {
    "expanded": (0, 114, 178), "goal": (0, 158, 115), "open": (170, 170, 170),
    "kinematics": (230, 159, 0), "sweep": (240, 228, 66), "transit": (204, 121, 167), "collision": (213, 94, 0),
}
"""Node colour per search-node status (:class:`caster_core.skill_planning.SearchNode`)."""


def search_tree_picture(nodes: Sequence[Any], solution: Sequence[int] = (), *, title: str = "search tree",
                        size: tuple[int, int] | None = None) -> Image:
    """A planner's search tree (:class:`caster_core.skill_planning.SearchNode` objects): the
    root on top, one row per skill done, children under their parent; a node's colour is its
    status (:data:`TREE_COLOURS`: rejected for kinematics, transit or a predicted collision,
    expanded, never expanded, goal), the ``solution`` path thick with its calls written
    beside it, and under each row the calls tried there."""
    by_id = {n.id: n for n in nodes}
    children: dict[int | None, list[int]] = {}
    for n in nodes:
        children.setdefault(n.parent, []).append(n.id)
    depth = max((n.depth for n in nodes), default=0)
    # leaves left to right in search order; a parent sits over the middle of its children
    x: dict[int, float] = {}
    leaves = 0

    def place(i: int) -> None:
        nonlocal leaves
        kids = children.get(i, [])
        if not kids:
            x[i] = leaves
            leaves += 1
            return
        for k in kids:
            place(k)
        x[i] = 0.5 * (x[kids[0]] + x[kids[-1]])

    for root in children.get(None, []):
        place(root)
    W, H = size or (int(np.clip(120 + 16 * leaves, 640, 2400)), int(120 + 90 * max(depth, 1)))
    img = np.full((H, W, 3), 255, np.uint8)
    fonts = _fonts(W)
    _put(img, title, W / 2, 18, fonts["title"], align="center")
    left, right, top, bottom = 150, W - 20, 60, H - 50
    step_x = (right - left) / max(leaves - 1, 1)
    step_y = (bottom - top) / max(depth, 1)

    def at(i: int) -> tuple[int, int]:
        n = by_id[i]
        return round(left + step_x * x[i] if leaves > 1 else (left + right) / 2), round(top + step_y * n.depth)

    on_path = set(solution)
    for n in nodes:
        if n.parent is not None and n.parent in by_id:
            thick = n.id in on_path and n.parent in on_path
            cv2.line(img, at(n.parent), at(n.id), (0, 0, 0) if thick else _GRID if n.status == "open" else _AXIS, 3 if thick else 1, cv2.LINE_AA)
    radius = int(np.clip(step_x * 0.35, 3, 7))
    for n in nodes:
        cx, cy = at(n.id)
        colour = TREE_COLOURS.get(n.status, _INK)
        if n.status in ("kinematics", "sweep", "transit", "collision"):
            r = radius
            cv2.line(img, (cx - r, cy - r), (cx + r, cy + r), colour, 2, cv2.LINE_AA)
            cv2.line(img, (cx - r, cy + r), (cx + r, cy - r), colour, 2, cv2.LINE_AA)
        else:
            cv2.circle(img, (cx, cy), radius + (2 if n.id in on_path else 0), colour, -1, cv2.LINE_AA)
    for d in range(1, depth + 1):
        calls = sorted({n.call for n in nodes if n.depth == d and n.call})
        text = calls[0] if len(calls) == 1 else f"{len(calls)} calls: {', '.join(calls)}"
        _put(img, _fit(text, fonts["tick"], left - 12), 8, top + step_y * d - 14, fonts["tick"])
    for i in solution:
        n = by_id.get(i)
        if n is not None and n.call:
            cx, cy = at(i)
            _put(img, f"{n.call} #{n.sample}", cx + radius + 4, cy, fonts["tick"], colour=(0, 0, 0))
    cx = 8
    for status, colour in TREE_COLOURS.items():
        cv2.circle(img, (cx + 6, H - 20), 6, colour, -1, cv2.LINE_AA)
        label = {"kinematics": "rejected: kinematics", "sweep": "rejected: arm hits", "transit": "rejected: transit",
                 "collision": "rejected: effect collides"}.get(status, status)
        _put(img, label, cx + 16, H - 20, fonts["tick"])
        cx += 28 + _text_size(label, fonts["tick"])[0]
    return img


def save_png(path: str | Path, image: ArrayLike) -> Path:
    """Write an RGB ``uint8 (H, W, 3)`` image as a PNG at ``path`` atomically (temp file, then
    rename); returns the path."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise BadInputError(f"save_png needs a uint8 (H, W, 3) RGB image, got {img.dtype} {img.shape}")
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(img[:, :, ::-1]))
    if not ok:
        raise OSError(f"could not encode a PNG for {path}")
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(encoded.tobytes())
    return path
