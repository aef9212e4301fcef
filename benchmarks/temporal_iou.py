"""How well a TemporalSegmenter cuts recorded demonstrations into skills: temporal IoU against
the recorded truth.

For each demonstration folder under DEMOS_ROOT (``caster_core.demos.demo_folders``: folders with
a ``demo.json``), the segmenter cuts the demonstration with the task's object descriptions and
its segments are compared with ``load_truth(folder).segments``:

- segments are matched in order by name (the longest common subsequence of the two name
  sequences; among equally long ones the one with the larger total IoU);
- ``iou``: the sum of the matched pairs' IoU of their frame intervals ``[start, end)``,
  divided by the larger of the two segment counts (a missed or an extra segment counts 0);
  1 when neither has a segment;
- ``boundary_error_s``: the mean over matched pairs of |start - start'| and |end - end'| in
  seconds (null without a match);
- ``entity_agreement``: the fraction of matched pairs with the same entities and anchor
  (null without a match);
- ``count_ok``: the same number of segments as the truth.

Usage::

    python benchmarks/temporal_iou.py DEMOS_ROOT [--segmenter contact] [--config JSON]

One line per demonstration, then the means; the last line of stdout is one JSON object of the
figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.demos import SkillSegment, demo_folders, load_demo, load_truth


def interval_iou(a: SkillSegment, b: SkillSegment) -> float:
    """IoU of the frame intervals ``[start, end)`` of two segments."""
    overlap = max(0, min(a.end, b.end) - max(a.start, b.start))
    union = (a.end - a.start) + (b.end - b.start) - overlap
    return overlap / union if union > 0 else 0.0


def match_in_order(predicted: Sequence[SkillSegment], truth: Sequence[SkillSegment]) -> list[tuple[int, int]]:
    """Index pairs ``(predicted, truth)`` of the longest in-order matching by name, ties broken
    by the larger total IoU."""
    n, m = len(predicted), len(truth)
    # best[i][j] = (matches, total IoU) of predicted[i:] against truth[j:]
    best = [[(0, 0.0)] * (m + 1) for _ in range(n + 1)]
    for i in range(n - 1, -1, -1):
        for j in range(m - 1, -1, -1):
            options = [best[i + 1][j], best[i][j + 1]]
            if predicted[i].name == truth[j].name:
                count, total = best[i + 1][j + 1]
                options.append((count + 1, total + interval_iou(predicted[i], truth[j])))
            best[i][j] = max(options)
    pairs, i, j = [], 0, 0
    while i < n and j < m:
        if predicted[i].name == truth[j].name:
            count, total = best[i + 1][j + 1]
            if best[i][j] == (count + 1, total + interval_iou(predicted[i], truth[j])):
                pairs.append((i, j))
                i, j = i + 1, j + 1
                continue
        if best[i][j] == best[i + 1][j]:
            i += 1
        else:
            j += 1
    return pairs


def score(predicted: Sequence[SkillSegment], truth: Sequence[SkillSegment], fps: float) -> dict[str, Any]:
    """The figures of one demonstration (module docstring)."""
    pairs = match_in_order(predicted, truth)
    ious = [interval_iou(predicted[i], truth[j]) for i, j in pairs]
    most = max(len(predicted), len(truth))
    errors = [abs(getattr(predicted[i], edge) - getattr(truth[j], edge)) / fps for i, j in pairs for edge in ("start", "end")]
    agree = [predicted[i].entities == truth[j].entities and predicted[i].anchor == truth[j].anchor for i, j in pairs]
    return {
        "iou": float(sum(ious) / most) if most else 1.0,
        "boundary_error_s": float(np.mean(errors)) if errors else None,
        "entity_agreement": float(np.mean(agree)) if agree else None,
        "count_ok": len(predicted) == len(truth),
        "segments": len(predicted),
        "truth_segments": len(truth),
        "matched": len(pairs),
    }


def _mean(values: Sequence[Any]) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def evaluate(folders: Sequence[Path], segmenter: Any, root: Path | None = None) -> dict[str, Any]:
    """Per-demonstration figures and their means for ``segmenter`` over ``folders``."""
    rows = []
    for folder in folders:
        demo, truth = load_demo(folder), load_truth(folder)
        start = time.perf_counter()
        segments = tuple(segmenter.segment(demo, demo.task.object_descriptions()))
        row = {"demo": str(folder.relative_to(root)) if root is not None and folder != root else folder.name,
               **score(segments, truth.segments, demo.fps), "seconds": round(time.perf_counter() - start, 3),
               "predicted": [f"{s.key} [{s.start}, {s.end})" for s in segments]}
        rows.append(row)
    return {
        "demos": len(rows),
        "mean_iou": _mean([r["iou"] for r in rows]),
        "mean_boundary_error_s": _mean([r["boundary_error_s"] for r in rows]),
        "mean_entity_agreement": _mean([r["entity_agreement"] for r in rows]),
        "count_ok": int(sum(r["count_ok"] for r in rows)),
        "per_demo": rows,
    }


def _text(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main(argv: Sequence[str] | None = None, registry: Any = None, out: Any = None) -> dict[str, Any]:
    out = out or sys.stdout
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="a demonstration folder, or a folder with demonstration folders below it")
    parser.add_argument("--segmenter", default="contact", help="the temporal_segmenter plugin's name")
    parser.add_argument("--config", default="{}", help="the segmenter's config as JSON, e.g. '{\"close_margin_m\": 0.006}'")
    args = parser.parse_args(argv)
    if registry is None:
        from caster_core.registry import Registry

        registry = Registry.discover()
    config: Mapping[str, Any] = json.loads(args.config)
    segmenter = registry.create("temporal_segmenter", args.segmenter, config)
    folders = demo_folders(args.root)
    figures = evaluate(folders, segmenter, args.root)
    print(f"{'demo':40s} {'iou':>6s} {'bound_s':>8s} {'entities':>8s} {'count':>7s}", file=out)
    for row in figures["per_demo"]:
        print(f"{row['demo'][:40]:40s} {row['iou']:6.3f} {_text(row['boundary_error_s']):>8s} "
              f"{_text(row['entity_agreement'], 2):>8s} {row['segments']:>3d}/{row['truth_segments']:<3d}", file=out)
    print(f"{'mean':40s} {_text(figures['mean_iou']):>6s} {_text(figures['mean_boundary_error_s']):>8s} "
          f"{_text(figures['mean_entity_agreement'], 2):>8s} {figures['count_ok']:>3d}/{figures['demos']:<3d}", file=out)
    result = {"segmenter": args.segmenter, "config": dict(config), **figures}
    print(json.dumps(result), file=out)
    return result


if __name__ == "__main__":
    main()
