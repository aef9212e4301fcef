"""The reports in a real browser: headless chromium, driven by playwright, opens them through
file://, can play H.264, and every <video> loads and plays, with no console error and no page
error.

Chromium is ``$CASTER_CHROMIUM`` or ``chromium`` on PATH; without one the tests skip, unless
``CASTER_REQUIRE_BROWSER=1`` (CI sets it), when they fail. ``CASTER_REPORTS=a.html,b.html``
checks those pages too (reports of real runs)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from caster_core.report import write_report

pytestmark = pytest.mark.browser

TASK = "tiny_block_in_bowl"
H264 = 'video/mp4; codecs="avc1.42E01E"'


def _unavailable(reason: str) -> None:
    if os.environ.get("CASTER_REQUIRE_BROWSER", "") == "1":
        pytest.fail(f"CASTER_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    executable = os.environ.get("CASTER_CHROMIUM") or shutil.which("chromium")
    if not executable or not Path(executable).is_file():
        _unavailable("no chromium: install Debian's chromium or set CASTER_CHROMIUM to its executable")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (the test extra: pip install -e .[test])")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=["--no-sandbox", "--autoplay-policy=no-user-gesture-required"])
        try:
            yield browser
        finally:
            browser.close()


PLAY_ALL = """async () => {
  const results = [];
  for (const v of document.querySelectorAll('video')) {
    v.muted = true;
    if (v.readyState < 2) {
      await new Promise((ok, fail) => {
        v.addEventListener('loadeddata', ok, {once: true});
        v.addEventListener('error', () => fail(new Error('cannot load ' + v.currentSrc)), {once: true});
        v.load();
      });
    }
    const loaded = v.readyState;
    const start = v.currentTime;
    await v.play();
    const deadline = performance.now() + 5000;
    while (v.currentTime <= start + 0.1 && performance.now() < deadline) {
      await new Promise(r => setTimeout(r, 50));
    }
    v.pause();
    results.push({src: v.currentSrc, readyState: loaded, advanced: v.currentTime - start,
                  width: v.videoWidth, error: v.error && v.error.code});
  }
  return results;
}"""


def check_page(browser: Any, page_path: Path) -> list[dict[str, Any]]:
    """Open ``page_path``; assert H.264 support, every video loading and playing, no errors;
    returns one record per video."""
    page = browser.new_page()
    problems: list[str] = []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))
    try:
        page.goto(page_path.resolve().as_uri(), wait_until="load")
        assert page.evaluate(f"document.createElement('video').canPlayType('{H264}')"), "the browser cannot play H.264"
        videos = page.evaluate(PLAY_ALL)
        assert page.locator("video").count() == len(videos)
        for v in videos:
            assert v["readyState"] >= 2 and v["error"] is None and v["width"] > 0, v
            assert v["advanced"] > 0.1, f"{v['src']} did not play"
        assert not problems, problems
        return videos
    finally:
        page.close()


def test_bench_and_run_reports_play(browser: Any, bench_dir: Path) -> None:
    report = write_report(bench_dir)
    assert check_page(browser, report.html) == []  # the bench page has no videos
    page = browser.new_page()
    try:  # a Table I link opens the run's report
        page.goto(report.html.resolve().as_uri())
        page.click(f'a[href="{TASK}/caster/report.html"]')
        page.wait_for_load_state("load")
        assert page.url.endswith(f"{TASK}/caster/report.html") and "caster run report" in page.title()
    finally:
        page.close()
    for run in report.runs:
        videos = check_page(browser, run.html)
        assert len(videos) == sum(p.suffix == ".mp4" for p in run.files) > 0


def test_given_reports_play(browser: Any) -> None:
    pages = [Path(p) for p in os.environ.get("CASTER_REPORTS", "").split(",") if p]
    if not pages:
        pytest.skip("CASTER_REPORTS names no report pages to check")
    for page_path in pages:
        videos = check_page(browser, page_path)
        print(f"{page_path}: {page_path.stat().st_size} bytes, {len(videos)} videos loaded and played")


@pytest.mark.slow  # the README's main run: about 2.5 min on 2 cores
def test_the_readme_main_run_report_plays(browser: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from caster_core.cli.main import main

    root = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(root)
    run_dir = tmp_path / "caster-banana"
    assert main(["pipeline", "run", "pipelines/caster.yaml", "--set", "task=banana_in_pan", "--out", str(run_dir)]) == 0
    report = write_report(run_dir)
    videos = check_page(browser, report.html)
    assert len(videos) == sum(p.suffix == ".mp4" for p in report.files) > 1  # the kept videos and the best rollout
