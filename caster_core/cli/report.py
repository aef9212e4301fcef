"""``caster report``: an HTML page of a run directory or a bench directory (docs/report.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from caster_core.report.h264 import DEFAULT_CRF


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


def report(
    path: Path = typer.Argument(..., help="A run directory of `caster pipeline run` or the --out folder of `caster bench`."),
    runs: bool = typer.Option(True, "--runs/--no-runs",
                              help="Bench: also write each run's report (default), or only link those that exist."),
    crf: int = typer.Option(DEFAULT_CRF, "--crf", help="H.264 quality of the videos: 1 best .. 51 smallest."),
    force: bool = typer.Option(False, "--force", help="Encode every video again, even where it is up to date."),
) -> None:
    """Write an HTML report of a run or a bench: PATH/report.html, its videos in PATH/report/."""
    from caster_core.report import write_report

    written = write_report(path, runs=runs, crf=crf, force=force)
    videos = sum(p.suffix == ".mp4" for p in written.files)
    typer.echo(f"report: {written.html} ({_size(written.html.stat().st_size)}; {videos} videos, "
               f"{_size(written.size_bytes)} with them)")
    if written.runs:
        typer.echo(f"run reports: {len(written.runs)}, {_size(written.total_bytes - written.size_bytes)} in all")
