"""Where a report lands and what it wrote.

A report of folder ``D`` is ``D/report.html`` plus ``D/report/``, the videos it plays
(H.264 mp4s, referenced by relative paths); pictures are inside the HTML as ``data:`` URIs.
Copying ``report.html`` together with ``report/`` keeps the page whole.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["ASSETS", "HTML_NAME", "Report", "relative"]

HTML_NAME = "report.html"
ASSETS = "report"


@dataclass(frozen=True)
class Report:
    """One written report: its page, the files beside it it references, and, for a bench, the
    run reports it links to."""

    kind: str  # "run" or "bench"
    html: Path
    files: tuple[Path, ...] = ()
    runs: tuple[Report, ...] = ()

    @property
    def size_bytes(self) -> int:
        """The page and its files, without the linked run reports."""
        return sum(p.stat().st_size for p in (self.html, *self.files) if p.is_file())

    @property
    def total_bytes(self) -> int:
        """The page, its files and every linked run report."""
        return self.size_bytes + sum(r.total_bytes for r in self.runs)


def relative(path: Path, start: Path) -> str:
    """``path`` relative to the folder ``start``, with ``/`` separators (for ``href``/``src``)."""
    import os

    return Path(os.path.relpath(path, start)).as_posix()
