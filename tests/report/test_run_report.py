"""The report of a run directory: every section from the run's files, videos as H.264 beside
the page and referenced relatively, text escaped, a rerun that re-encodes nothing, a partial
run, and `caster report` on good and bad input."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import av
import pytest

from caster_core.cli.main import main
from caster_core.pipeline.rundir import read_json
from caster_core.report import write_report
from caster_core.report.h264 import Transcoder, mp4_boxes
from caster_core.report.run import is_run_dir, write_run_report

SRC = re.compile(r'<source src="([^"]+)"')


def video_sources(html: str) -> list[str]:
    return SRC.findall(html)


def test_the_page_shows_the_run(run_dir: Path) -> None:
    report = write_run_report(run_dir)
    html = report.html.read_text(encoding="utf-8")
    assert report.html == run_dir / "report.html" and report.kind == "run"
    for section in ("task", "success", "rollouts", "videos", "tracks", "reference", "optimization"):
        assert f'<section id="{section}">' in html, section
        assert f'href="#{section}"' in html  # the contents line
    task = read_json(run_dir / "manifest.json")["task"]
    assert task in html and "a person puts the red block into the blue bowl" in html
    assert "the bench" not in html  # a copy of a bench's run, but no bench page to go back to
    summary = read_json(run_dir / "summary.json")["transfer"]
    assert f"{100 * summary['mean']:.1f} ± {100 * summary['standard_error']:.1f}" in html
    for r in (0, 1):  # every execution has its row with its cost
        for x in read_json(run_dir / "optimizer" / f"run_{r:03d}.json")["executions"]:
            assert f"{x['cost']:.4f}" in html or f"{x['cost']:.4g}" in html
    verdict = read_json(run_dir / "validator" / "seed_000.json")
    assert all(reason in html for reason in verdict["reasons"])
    assert html.count("data:image/") >= 4  # observation, track, reference, cost: inline


def test_videos_are_h264_beside_the_page(run_dir: Path) -> None:
    report = write_run_report(run_dir)
    html = report.html.read_text(encoding="utf-8")
    sources = video_sources(html)
    seeds = sorted((run_dir / "video_generator").glob("seed_*.mp4"))
    assert len(sources) == len(seeds) + 1  # every video and the best rollout
    assert "report/rollouts/best_rollout.mp4" in sources
    assert sorted(report.files) == sorted(run_dir / s for s in sources)
    for source in sources:
        assert not source.startswith(("/", "file:")), source  # relative: the folder can move
        path = run_dir / source
        assert path.is_relative_to(run_dir / "report")
        with av.open(os.fspath(path)) as container:
            ctx = container.streams.video[0].codec_context
            assert (ctx.name, ctx.pix_fmt) == ("h264", "yuv420p")
        boxes = mp4_boxes(path)
        assert boxes.index("moov") < boxes.index("mdat")
    assert report.size_bytes == sum(p.stat().st_size for p in (report.html, *report.files))


def test_text_from_the_run_is_escaped(run_dir: Path) -> None:
    path = run_dir / "validator" / "seed_000.json"
    verdict = read_json(path)
    verdict["reasons"] = ['<script>alert("x")</script> & more']
    path.write_text(json.dumps(verdict))
    html = write_run_report(run_dir).html.read_text(encoding="utf-8")
    assert "<script>" not in html
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; more" in html


def test_a_second_report_encodes_nothing_and_drops_stale_videos(run_dir: Path) -> None:
    first = write_run_report(run_dir)
    stale = run_dir / "report" / "videos" / "seed_999.mp4"
    stale.write_bytes(b"old")
    transcoder = Transcoder()
    again = write_run_report(run_dir, transcoder=transcoder)
    assert transcoder.encoded == 0 and transcoder.kept == len(first.files)
    assert again.html.read_text() == first.html.read_text() and not stale.exists()


def test_a_run_that_failed_early_has_a_page(tmp_path: Path) -> None:
    run = tmp_path / "failed"
    run.mkdir()
    (run / "manifest.json").write_text(json.dumps({"pipeline": "demo", "status": "failed", "task": "t",
                                                   "error": "stage 'tracker' (plugin 'x') failed: boom"}))
    assert is_run_dir(run)
    html = write_run_report(run).html.read_text(encoding="utf-8")
    assert "status failed" in html and "failed: boom" in html and "<video" not in html


def test_cli_writes_the_report_and_says_where(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"report: {run_dir / 'report.html'} (") and "4 videos" in out
    assert write_report(run_dir).html == run_dir / "report.html"


@pytest.mark.parametrize("make, message", [
    (lambda tmp: tmp / "missing", "no such folder"),
    (lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt", "is a file"),
    (lambda tmp: tmp, "neither a run directory nor a bench directory"),
])
def test_cli_bad_input_is_one_line_and_exit_2(make, message: str, tmp_path: Path,  # noqa: ANN001 - a lambda
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(make(tmp_path))]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[0].startswith("error: ") and message in err[0] and err[1].startswith("hint: ")
