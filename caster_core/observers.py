"""The core's own hook implementations: one structured log line per stage and per run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from caster_core.hooks import hookimpl
from caster_core.logs import get_logger


@hookimpl
def caster_stage_finished(run_dir: Path, stage: str, plugin: str, duration_s: float, cached: int, computed: int) -> None:
    get_logger(run=run_dir.name, stage=stage, plugin=plugin).info(
        "stage finished", duration_s=round(duration_s, 3), cached=cached, computed=computed
    )


@hookimpl
def caster_run_finished(run_dir: Path, summary: dict[str, Any]) -> None:
    get_logger(run=run_dir.name).info("run finished", run_dir=str(run_dir), duration_s=summary.get("duration_s"))
