"""The report of a bench directory: Table I from results.json with each cell linked to its
run's report, the chart inline, no videos on the bench page; the run reports written with it
(shared videos encoded once) or only linked."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from caster_core.cli.main import main
from caster_core.errors import BadInputError
from caster_core.pipeline.rundir import read_json
from caster_core.report import is_bench_dir, is_run_dir, write_report
from caster_core.report.bench import write_bench_report
from caster_core.report.h264 import Transcoder

TASK = "tiny_block_in_bowl"
HREF = re.compile(r'href="([^"#]+)"')


def test_table_one_links_every_run_report(bench_dir: Path) -> None:
    assert is_bench_dir(bench_dir) and not is_run_dir(bench_dir)
    transcoder = Transcoder()
    report = write_bench_report(bench_dir, transcoder=transcoder)
    html = report.html.read_text(encoding="utf-8")
    results = read_json(bench_dir / "results.json")
    for method in ("retarget", "caster"):
        cell = results["results"][TASK][method]
        assert f"{100 * cell['mean']:.1f} ± {100 * cell['standard_error']:.1f}" in html
        assert f'href="{TASK}/{method}/report.html"' in html
        assert (bench_dir / TASK / method / "report.html").is_file()
    overall = results["overall"]["caster"]
    assert f"{100 * overall['mean']:.1f} ± {100 * overall['standard_error']:.1f}" in html
    assert "Table I" in html and "data:image/png;base64," in html  # results.png inline
    assert "<video" not in html and report.html.stat().st_size < 200_000
    for href in HREF.findall(html):
        assert (bench_dir / href).is_file(), href
    assert len(report.runs) == 2 and report.total_bytes > report.size_bytes
    # the methods share their videos: each is encoded once, then copied
    videos = len(list((bench_dir / TASK / "caster" / "video_generator").glob("seed_*.mp4")))
    assert transcoder.copied == videos and transcoder.encoded == videos + 2  # + one best rollout per method
    run_page = (bench_dir / TASK / "caster" / "report.html").read_text(encoding="utf-8")
    assert 'href="../../report.html"' in run_page  # back to the bench


def test_without_runs_only_existing_reports_are_linked(bench_dir: Path) -> None:
    html = write_bench_report(bench_dir, runs=False).html.read_text(encoding="utf-8")
    assert "report.html" not in html.replace('href="#', "")
    assert not (bench_dir / TASK / "caster" / "report.html").exists()
    write_report(bench_dir / TASK / "caster")
    html = write_bench_report(bench_dir, runs=False).html.read_text(encoding="utf-8")
    assert f'href="{TASK}/caster/report.html"' in html and f'href="{TASK}/retarget/report.html"' not in html


def test_cli_on_a_bench(bench_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(bench_dir)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"report: {bench_dir / 'report.html'} (") and "0 videos" in lines[0]
    assert lines[1].startswith("run reports: 2, ")


def test_a_folder_without_results_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="results.json"):
        write_bench_report(tmp_path)
