"""The report of a bench directory (what ``caster bench`` writes, :mod:`caster_core.bench`):
Table I with every cell linked to its run's report, the results chart, the executions by the
stage they failed at, and the time per task and method.

The bench page holds no videos; each ``<task>/<method>/`` run directory gets its own report
(:mod:`.run`), written here unless asked not to, so the page stays small. Read from
``results.json``; the run directories are those of the bench's layout.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from caster_core.bench import percent
from caster_core.failures import CATEGORIES
from caster_core.pipeline.rundir import read_json
from caster_core.report.h264 import Transcoder
from caster_core.report.html import Html, el, link, page, table
from caster_core.report.output import HTML_NAME, Report, relative
from caster_core.report.run import is_run_dir, write_run_report

__all__ = ["is_bench_dir", "write_bench_report"]


def _results(bench_dir: Path) -> dict[str, Any] | None:
    try:
        data = read_json(Path(bench_dir) / "results.json")
    except (OSError, ValueError):
        return None
    ok = isinstance(data, dict) and all(k in data for k in ("tasks", "methods", "results"))
    return data if ok else None


def is_bench_dir(path: Path) -> bool:
    """True for a folder with the ``results.json`` of ``caster bench``."""
    return _results(Path(path)) is not None


def _minutes(seconds: float | None) -> str:
    return "–" if seconds is None else f"{seconds / 60:.1f}"


class _BenchPage:
    def __init__(self, bench_dir: Path, results: Mapping[str, Any], reports: Mapping[tuple[str, str], Report]) -> None:
        self.dir, self.results, self.reports = bench_dir, results, reports
        self.tasks: list[str] = list(results["tasks"])
        self.methods: list[str] = list(results["methods"])
        self.contents: list[tuple[str, str]] = []

    def _section(self, key: str, title: str, *children: object) -> Html:
        self.contents.append((key, title))
        return el("section", el("h2", title), *children, id=key)

    def cell(self, task: str, method: str) -> dict[str, Any]:
        return (self.results["results"].get(task) or {}).get(method) or {}

    def _linked(self, task: str, method: str, text: object) -> Html:
        report = self.reports.get((task, method))
        return link(relative(report.html, self.dir), text) if report is not None else el("span", text)

    def header(self) -> Html:
        r = self.results
        facts = [f"{len(self.tasks)} tasks × {len(self.methods)} methods", f"profile {r.get('profile') or 'as in the pipelines'}",
                 f"quick {'yes' if r.get('quick') else 'no'}"]
        if r.get("wall_s"):
            facts.append(f"wall clock {_minutes(r['wall_s'])} min")
        files = [link(n, n) for n in ("results.md", "results.csv", "results.json") if (self.dir / n).is_file()]
        files += [link(p.name, p.name) for p in sorted(self.dir.glob("transfer_*.md"))]
        return el("header", el("h1", f"Benchmark · {self.dir.name}"), el("p", " · ".join(facts), class_="meta"),
                  el("p", "Files: ", [(f, " ") for f in files], class_="small"))

    def table_one(self) -> Html:
        rows = []
        for task in self.tasks:
            cells: list[Any] = [task]
            for method in self.methods:
                c = self.cell(task, method)
                if not c:
                    cells.append("–")
                    continue
                text: list[Any] = [percent(c["mean"], c["standard_error"])]
                if c.get("status") == "failed":
                    text.append(el("span", " (failed)", class_="bad"))
                videos = f"{c['valid_videos']}/{c['videos']} videos kept" if c.get("videos") is not None else ""
                cells.append([self._linked(task, method, text), el("br"), el("span", videos, class_="small meta")])
            rows.append(cells)
        overall = self.results.get("overall") or {}
        rows.append([el("b", "overall"), *(el("b", percent(overall[m]["mean"], overall[m]["standard_error"]))
                                          if m in overall else "–" for m in self.methods)])
        rows.append(["mean of task means", *(f"{100 * overall[m]['mean_of_task_means']:.1f}" if m in overall else "–"
                                             for m in self.methods)])
        linked = "; each cell links to its run's report" if self.reports else ""
        return self._section("table-1", "Table I: success rate",
                             el("p", "Success rate in percent, mean ± standard error over the optimization runs of each task"
                                f"{linked}. Overall: every run of every task pooled.", class_="small meta"),
                             table(["task", *self.methods], rows, numeric=range(1, len(self.methods) + 1)))

    def chart(self) -> Html | None:
        from caster_core.report.html import data_uri

        png = self.dir / "results.png"
        if not png.is_file():
            return None
        return self._section("chart", "Chart", el("img", src=data_uri(png), alt="success rate per task and method"))

    def failures(self) -> Html | None:
        pooled = {m: Counter() for m in self.methods}
        for task in self.tasks:
            for m in self.methods:
                pooled[m].update(self.cell(task, m).get("failures") or {})
        if not any(pooled.values()):
            return None
        stages = [c for c in (*CATEGORIES[1:], "no_trajectory") if any(pooled[m][c] for m in self.methods)]
        header = ["method", "succeeded", *stages]
        rows = [[m, pooled[m]["success"], *(pooled[m][c] for c in stages)] for m in self.methods]
        per_task = [[self._linked(t, m, f"{t} / {m}"), Counter(self.cell(t, m).get("failures") or {})["success"],
                     *(Counter(self.cell(t, m).get("failures") or {})[c] for c in stages)]
                    for t in self.tasks for m in self.methods]
        numeric = range(1, len(header))
        return self._section("failures", "Executions by the stage they failed at",
                             el("p", "Every task pooled; no_trajectory counts runs (caster_core.failures).", class_="small meta"),
                             table(header, rows, numeric=numeric), el("h3", "Per task"),
                             table(["task / method", *header[1:]], per_task, numeric=numeric))

    def times(self) -> Html:
        rows = [[task, *(_minutes(self.cell(task, m).get("duration_s")) for m in self.methods)] for task in self.tasks]
        total = [sum(self.cell(t, m).get("duration_s") or 0.0 for t in self.tasks) for m in self.methods]
        rows.append([el("b", "all"), *(_minutes(s) for s in total)])
        failed = [(t, m, self.cell(t, m).get("error")) for t in self.tasks for m in self.methods
                  if self.cell(t, m).get("status") == "failed"]
        return self._section("time", "Time", el("p", "Minutes per run (each run's own time).", class_="small meta"),
                             table(["task", *self.methods], rows, numeric=range(1, len(self.methods) + 1)),
                             [el("h3", "Failed runs"), el("ul", [el("li", f"{t}/{m}: {e}") for t, m, e in failed])]
                             if failed else None)

    def render(self) -> str:
        sections = [s for s in (self.table_one(), self.chart(), self.failures(), self.times()) if s is not None]
        nav = el("nav", [link(f"#{key}", title) for key, title in self.contents], class_="small")
        return page(f"{self.dir.name} · caster bench report", self.header(), nav, sections,
                    el("footer", el("p", f"caster report of {self.dir.name}", class_="small meta")))


def write_bench_report(bench_dir: Path, *, runs: bool = True, transcoder: Transcoder | None = None) -> Report:
    """Write ``bench_dir/report.html``; with ``runs`` also every run directory's report
    (:func:`~.run.write_run_report`, videos shared between methods are encoded once), else
    the page links the run reports that exist. Returns what was written."""
    from caster_core.errors import BadInputError
    from caster_core.pipeline.rundir import write_text

    bench_dir = Path(bench_dir)
    results = _results(bench_dir)
    if results is None:
        raise BadInputError(f"{bench_dir} holds no results.json of caster bench",
                            "pass the --out folder of `caster bench`")
    transcoder = transcoder or Transcoder()
    reports: dict[tuple[str, str], Report] = {}
    for task in results["tasks"]:
        for method in results["methods"]:
            run_dir = bench_dir / task / method
            if not is_run_dir(run_dir):
                continue
            if runs:
                reports[(task, method)] = write_run_report(run_dir, transcoder=transcoder, bench_page=bench_dir / HTML_NAME)
            elif (run_dir / HTML_NAME).is_file():
                reports[(task, method)] = Report("run", run_dir / HTML_NAME)
    text = _BenchPage(bench_dir, results, reports).render()
    write_text(bench_dir / HTML_NAME, text)
    return Report("bench", bench_dir / HTML_NAME, (), tuple(reports.values()))
