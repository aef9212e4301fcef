"""HTML reports of pipeline runs and benches (``caster report``, docs/report.md).

- :mod:`.h264`: videos re-encoded as H.264 ``yuv420p`` mp4s with faststart, which browsers play;
- :mod:`.html`: escaped HTML building;
- :mod:`.output`: where a report lands (``report.html`` and ``report/``) and what it wrote;
- :mod:`.run`: the page of one run directory; :mod:`.bench`: the page of a bench directory.
"""

from __future__ import annotations

from pathlib import Path

from caster_core.errors import BadInputError, MissingFileError
from caster_core.report.bench import is_bench_dir, write_bench_report
from caster_core.report.h264 import DEFAULT_CRF, Transcoder
from caster_core.report.output import Report
from caster_core.report.run import is_run_dir, write_run_report

__all__ = ["Report", "is_bench_dir", "is_run_dir", "write_bench_report", "write_report", "write_run_report"]


def write_report(path: Path, *, runs: bool = True, crf: int = DEFAULT_CRF, force: bool = False) -> Report:
    """The report of ``path``: a bench directory's (with its runs' unless ``runs`` is False) or
    a run directory's. ``crf`` and ``force`` go to the :class:`~.h264.Transcoder`. Raises
    :class:`BadInputError` for a folder that is neither."""
    path = Path(path)
    if not path.exists():
        raise MissingFileError(f"no such folder: {path}", "pass a run directory of `caster pipeline run` or the --out of `caster bench`")
    if not path.is_dir():
        raise BadInputError(f"{path} is a file, not a folder",
                            "pass a run directory of `caster pipeline run` or the --out of `caster bench`")
    transcoder = Transcoder(crf=crf, force=force)
    if is_bench_dir(path):
        return write_bench_report(path, runs=runs, transcoder=transcoder)
    if is_run_dir(path):
        return write_run_report(path, transcoder=transcoder)
    raise BadInputError(f"{path} is neither a run directory nor a bench directory",
                        "a run directory has the manifest.json of `caster pipeline run`, a bench directory the "
                        "results.json of `caster bench`")
