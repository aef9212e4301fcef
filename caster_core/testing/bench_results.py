"""Comparing two bench folders (``caster bench --out``) that should hold the same results, as
the executor tests and ``benchmarks/executor_scaling.py`` do."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["UNCOMPARED_FIELDS", "comparable", "trajectory_bytes"]

UNCOMPARED_FIELDS = frozenset({"duration_s", "wall_s", "run_dir", "pieces", "out", "status", "stage_s"})
"""``results.json`` fields that differ between equal benches: times, paths, how a cell ran."""


def comparable(results: Any) -> Any:
    """``results`` (a loaded ``results.json``) without :data:`UNCOMPARED_FIELDS`, at any depth."""
    if isinstance(results, dict):
        return {k: comparable(v) for k, v in results.items() if k not in UNCOMPARED_FIELDS}
    if isinstance(results, list):
        return [comparable(v) for v in results]
    return results


def trajectory_bytes(out: Path) -> dict[str, bytes]:
    """Every trajectory file of the bench folder ``out`` (``<task>/<method>/optimizer/*.npz``),
    by its path relative to ``out``."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(Path(out).glob("*/*/optimizer/*.npz"))}
