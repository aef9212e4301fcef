"""The report of one pipeline run directory (what ``caster pipeline run`` writes,
:mod:`caster_core.pipeline.runner`): the task and its picture, the plugins per stage, the
success table with every execution, the rendered rollouts, every video with the validator's
verdict, the tracks, the feature reference with its weights, and the cost per iteration.

Everything is read from the run directory's files; a stage that did not run (or a run that
failed part way) leaves its section out or says what is missing. Videos are transcoded to
H.264 (:mod:`.h264`) into ``report/``; pictures are inline (:mod:`.output`).
"""

from __future__ import annotations

import functools
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from caster_core.bench import percent
from caster_core.failures import CATEGORIES
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.spec import STAGE_KEYS
from caster_core.report.h264 import Transcoder
from caster_core.report.html import Html, data_uri, el, link, page, table
from caster_core.report.output import ASSETS, HTML_NAME, Report, relative

__all__ = ["is_run_dir", "write_run_report"]

_SEED_VIDEO = re.compile(r"^seed_(\d+)\.mp4$")
_MAX_TRACK_CHARTS = 4


def is_run_dir(path: Path) -> bool:
    """True for a folder with the ``manifest.json`` of a pipeline run."""
    manifest = _json(Path(path) / "manifest.json")
    return isinstance(manifest, dict) and "pipeline" in manifest


def _json(path: Path) -> Any:
    """``path``'s JSON, or None for a file that is missing or unreadable (the page says so)."""
    try:
        return read_json(path)
    except (OSError, ValueError):
        return None


def _yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return None


def _num(value: Any, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}"


def _verdict(passed: Any) -> Html:
    if passed is None:
        return el("span", "–")
    return el("span", "yes" if passed else "no", class_="ok" if passed else "bad")


def _png_inline(path: Path, alt: str) -> Html | None:
    return el("img", src=data_uri(path), alt=alt) if path.is_file() else None


def _image_inline(image: np.ndarray, alt: str, *, jpeg: bool = False) -> Html:
    import cv2

    ok, encoded = cv2.imencode(".jpg" if jpeg else ".png", np.ascontiguousarray(image[:, :, ::-1]),
                               [cv2.IMWRITE_JPEG_QUALITY, 88] if jpeg else [])
    if not ok:
        raise OSError(f"could not encode the picture '{alt}'")
    return el("img", src=data_uri(encoded.tobytes(), "image/jpeg" if jpeg else "image/png"), alt=alt)


class _Page:
    """The run directory's files, read once, and the sections made from them."""

    def __init__(self, run_dir: Path, transcode: Transcoder, bench_page: Path | None) -> None:
        self.dir = run_dir
        self.bench_page = bench_page
        self.assets = run_dir / ASSETS
        self.transcode = transcode
        self.manifest: dict[str, Any] = _json(run_dir / "manifest.json") or {}
        self.summary: dict[str, Any] = _json(run_dir / "summary.json") or {}
        self.task: dict[str, Any] = _yaml(run_dir / "task.yaml") or {}
        self.written: list[Path] = []
        self.contents: list[tuple[str, str]] = []  # (id, title) of the sections made so far

    def _section(self, key: str, title: str, *children: object) -> Html:
        self.contents.append((key, title))
        return el("section", el("h2", title), *children, id=key)

    # --- helpers -----------------------------------------------------------------------------

    def _video(self, source: Path, target: Path, label: str) -> Html:
        out = self.transcode(source, target)
        self.written.append(out)
        return el("video", el("source", src=relative(out, self.dir), type="video/mp4"),
                  "Your browser does not play H.264 video.", controls=True, muted=True, loop=True, playsinline=True,
                  preload="auto", title=label)

    def _targets(self) -> list[str]:
        return [str(t) for t in self.task.get("targets") or []]

    # --- sections ----------------------------------------------------------------------------

    def header(self) -> Html:
        m, s = self.manifest, self.summary
        status = m.get("status", "unknown")
        facts = [f"pipeline {m.get('pipeline', '?')}", f"task {m.get('task') or self.task.get('name', '?')}",
                 f"status {status}", f"seed {m.get('seed', '?')}"]
        if s.get("duration_s") is not None:
            facts.append(f"{s['duration_s']:.0f} s")
        env = m.get("environment") or {}
        if env:
            facts.append(f"{env.get('cpu_model', '?')}, {env.get('cpu_count', '?')} cores, caster-core {m.get('caster_core_version', '?')}")
        up = [el("p", link(relative(self.bench_page, self.dir), "← the bench"), class_="small")] if self.bench_page else []
        error = [el("p", f"error: {m['error']}", class_="bad")] if m.get("error") else []
        files = [link(n, n) for n in ("spec.yaml", "task.yaml", "manifest.json", "summary.json") if (self.dir / n).is_file()]
        return el("header", up, el("h1", f"{m.get('pipeline', 'run')} · {self.task.get('name', m.get('task', ''))}"),
                  el("p", " · ".join(facts), class_="meta"), error,
                  el("p", "Files: ", [(f, " ") for f in files], class_="small"))

    def task_section(self) -> Html:
        t = self.task
        rows = [("prompt", t.get("prompt", "–")), ("targets", ", ".join(self._targets()) or "–"),
                ("context", ", ".join(t.get("context") or []) or "–"),
                ("irrelevant", ", ".join(t.get("irrelevant") or []) or "–")]
        picture: Any = "no observation picture"
        png = self.dir / "observation.png"
        if png.is_file():
            import cv2

            bgr = cv2.imread(str(png), cv2.IMREAD_COLOR)
            picture = _image_inline(bgr[:, :, ::-1], "observation", jpeg=True) if bgr is not None else picture
            picture = [picture, el("p", "What the robot sees (observation.png).", class_="small meta")]
        stages = self.manifest.get("stages") or {}
        plugins = self.manifest.get("plugins") or {}
        stage_rows = []
        for key in sorted(stages, key=lambda k: STAGE_KEYS.index(k) if k in STAGE_KEYS else len(STAGE_KEYS)):
            stats = stages[key]
            info = plugins.get(key, {})
            stage_rows.append((key, f"{info.get('plugin', stats.get('plugin', '?'))} ({info.get('distribution', '?')} "
                                    f"{info.get('version', '')})".replace(" )", ")"), stats.get("status", "?"),
                               _num(stats.get("computed")), _num(stats.get("cached")), _num(stats.get("duration_s"), 2)))
        return self._section("task", "Task",
                  el("div", el("div", table(("", ""), rows)), el("div", picture), class_="grid"),
                  el("h3", "Stages"),
                  table(("stage", "plugin", "status", "computed", "cached", "seconds"), stage_rows, numeric=(3, 4, 5))
                  if stage_rows else el("p", "no stage ran"))

    def success_section(self) -> Html | None:
        transfer = self.summary.get("transfer")
        runs = self._runs
        if not transfer and not runs:
            return None
        parts: list[Any] = []
        if transfer:
            failures = transfer.get("failures") or {}
            failed = [c for c in (*CATEGORIES[1:], "no_trajectory") if failures.get(c)]
            header = ("success %", "runs", "executions", "succeeded", *failed)
            parts.append(table(header, [(percent(transfer["mean"], transfer["standard_error"]), transfer["num_runs"],
                                         transfer["num_executions"], failures.get("success", "–"),
                                         *(failures[c] for c in failed))], numeric=range(len(header))))
            parts.append(el("p", "Mean ± standard error over the optimization runs; a run scores the share of its "
                            "executions (each in its own perturbed evaluation world) that succeeded. Failed executions "
                            "are counted by the stage they failed at (no_trajectory counts runs).", class_="small meta"))
        rows = []
        for record in runs:
            for x in record.get("executions") or []:
                rows.append((record.get("run"), record.get("video_seed"), x.get("execution"), _num(x.get("cost"), 4),
                             _num(x.get("violation")), _verdict(x.get("success")), x.get("failure", "–"), x.get("reason", "")))
            if record.get("status") != "executed":
                rows.append((record.get("run"), record.get("video_seed"), "–", "–", "–", _verdict(False), "no_trajectory",
                             record.get("reason", "")))
        if rows:
            parts += [el("h3", "Executions"),
                      table(("run", "video", "execution", "cost", "violation", "success", "failed at", "why"), rows,
                            numeric=(0, 1, 2, 3, 4))]
        return self._section("success", "Success", parts)

    def rollouts_section(self) -> Html | None:
        folder = self.dir / "optimizer"
        sources = sorted(folder.glob("*.mp4")) if folder.is_dir() else []
        if not sources:
            return None
        cards = []
        for source in sources:
            meta = (_json(source.with_suffix(".json")) or {}).get("provenance") or {}
            facts = [f"run {meta['run']}, execution {meta.get('execution')}" if "run" in meta else source.stem]
            if "success" in meta:
                facts.append("succeeded" if meta["success"] else "failed")
            if "cost" in meta:
                facts.append(f"cost {_num(meta['cost'], 4)}")
            cards.append(el("div", self._video(source, self.assets / "rollouts" / source.name, source.stem),
                            el("p", el("b", source.name), " · ", " · ".join(facts)),
                            el("p", meta.get("world", ""), class_="small meta"), class_="card"))
        return self._section("rollouts", "Chosen trajectories in the twin",
                  el("p", "The best execution, re-run in its evaluation world and rendered from the task's camera.",
                     class_="small meta"), el("div", cards, class_="grid"))

    def videos_section(self) -> Html | None:
        folder = self.dir / "video_generator"
        seeds = sorted(int(m.group(1)) for p in folder.glob("seed_*.mp4") if (m := _SEED_VIDEO.match(p.name))) \
            if folder.is_dir() else []
        if not seeds:
            return None
        kept = set(self.summary.get("kept") or [])
        first = _json(folder / f"seed_{seeds[0]:03d}.json") or {}
        prov = first.get("provenance") or {}
        about = ", ".join(f"{k} {prov[k]}" for k in ("generator", "profile", "model") if k in prov)
        cards = []
        for seed in seeds:
            item = f"seed_{seed:03d}"
            verdict = _json(self.dir / "validator" / f"{item}.json")
            if verdict is None:
                status: Any = "no verdict"
            else:
                passed = bool(verdict.get("passed"))
                status = [el("span", "kept" if passed else "rejected", class_="ok" if passed else "bad"),
                          f" · score {_num(verdict.get('score'), 2)}"]
            reasons = verdict.get("reasons") if verdict else []
            cards.append(el("div", self._video(folder / f"{item}.mp4", self.assets / "videos" / f"{item}.mp4", item),
                            el("p", el("b", f"video {seed}"), " · ", status),
                            el("ul", [el("li", r) for r in reasons], class_="small") if reasons else None,
                            class_="card"))
        counts = f"{len(seeds)} videos" + (f", {len(kept)} kept by the validator" if self.summary.get("kept") is not None else "")
        clock = f"{first.get('num_frames', '?')} frames at {first.get('fps', '?'):g} fps" if first.get("fps") else ""
        return self._section("videos", "Videos and the validator's verdicts",
                  el("p", counts + (f" ({', '.join(filter(None, (about, clock)))})" if about or clock else ""), class_="meta"),
                  el("div", cards, class_="grid"))

    def tracks_section(self) -> Html | None:
        from caster_core.pipeline.artifacts import load_tracks

        folder = self.dir / "tracker"
        items = sorted(p.stem for p in folder.glob("seed_*.npz")) if folder.is_dir() else []
        if not items:
            return None
        tracks = {int(i.split("_")[1]): load_tracks(folder, i) for i in items}
        fps = float((_json(self.dir / "video_generator" / f"{items[0]}.json") or {}).get("fps") or
                    (self.task.get("clock") or {}).get("fps") or 24.0)
        names = [n for n in self._targets() if any(n in t for t in tracks.values())][:_MAX_TRACK_CHARTS]
        charts = [self._track_chart(name, [t[name] for t in tracks.values() if name in t], fps) for name in names]
        rows = []
        for seed, video in tracks.items():
            cells: list[Any] = [seed]
            for name in names:
                track = video.get(name)
                if track is None:
                    cells += ["–", "–", "–"]
                    continue
                p = np.asarray(track.poses_W)[:, :3]
                seen = np.asarray(track.visibility, bool)
                steps = np.linalg.norm(np.diff(p[seen], axis=0), axis=1) if seen.sum() > 1 else np.zeros(0)
                cells += [f"{100 * seen.mean():.0f}", _num(float(np.mean(track.confidence)), 2), _num(float(steps.sum()), 3)]
            rows.append(cells)
        header = ["video", *(f"{n}: {c}" for n in names for c in ("visible %", "confidence", "path m"))]
        return self._section("tracks", "Tracks",
                  el("p", f"{len(tracks)} tracked videos, object positions in the world frame W (the robot's base); "
                     "frames where the object is not visible are gaps.", class_="meta"),
                  charts, table(header, rows, numeric=range(len(header))))

    def _track_chart(self, name: str, tracks: Sequence[Any], fps: float) -> Html:
        from caster_core import plots

        length = min(len(t.poses_W) for t in tracks)
        stacked = np.stack([np.where(np.asarray(t.visibility[:length], bool)[:, None], np.asarray(t.poses_W)[:length, :3], np.nan)
                            for t in tracks])
        times = np.arange(length) / fps
        with warnings.catch_warnings():  # a frame no video saw is a gap (an all-NaN slice)
            warnings.simplefilter("ignore", RuntimeWarning)
            median, lo, hi = np.nanmedian(stacked, 0), np.nanmin(stacked, 0), np.nanmax(stacked, 0)
        series = [(axis, times, median[:, i]) for i, axis in enumerate("xyz")]
        bands = {axis: (times, lo[:, i], hi[:, i]) for i, axis in enumerate("xyz")}
        image = plots.line_chart(series, bands=bands, title=f"{name}: median over {len(tracks)} videos, band min..max",
                                 x_label="time [s]", y_label="position in W [m]", size=(800, 420))
        return el("p", _image_inline(image, f"track of {name}"))

    def reference_section(self) -> Html | None:
        meta = _json(self.dir / "feature_extractor" / "reference.json")
        png = self.dir / "plots" / "reference.png"
        if meta is None and not png.is_file():
            return None
        parts: list[Any] = []
        picture = _png_inline(png, "feature reference")
        npz = self.dir / "feature_extractor" / "reference.npz"
        weights = None
        if npz.is_file():
            with np.load(npz) as data:
                reference, weights = data["reference"], data["weights"]
            if picture is None and meta is not None:
                picture = self._reference_picture(reference, weights, meta)
        if picture is not None:
            parts += [picture, el("p", "Top: the reference features over time; below: each time step's weight (the band), "
                                  "smaller where the videos disagree.", class_="small meta")]
        if meta is not None:
            relations = meta.get("relations") or []
            parts.append(table(("target", "context", "dimensions"),
                               [(r.get("target"), r.get("context"), ", ".join(r.get("dimensions") or [])) for r in relations]))
        if weights is not None and weights.size:
            parts.append(el("p", f"{reference.shape[0]} time steps × {reference.shape[1]} features; weight min "
                            f"{_num(float(weights.min()))}, mean {_num(float(weights.mean()))}, max {_num(float(weights.max()))}.",
                            class_="small"))
        return self._section("reference", "Feature reference", parts)

    def _reference_picture(self, reference: np.ndarray, weights: np.ndarray, meta: Mapping[str, Any]) -> Html:
        from caster_core import plots
        from caster_core.types import FeatureReference

        fps = float((self.task.get("clock") or {}).get("fps") or 24.0)
        ref = FeatureReference(reference=reference, weights=weights, relations=(), metadata=meta.get("metadata") or {})
        return _image_inline(plots.reference_plot(ref, np.arange(reference.shape[0]) / fps), "feature reference")

    def optimization_section(self) -> Html | None:
        runs = self._runs
        png = _png_inline(self.dir / "plots" / "cost.png", "cost per iteration")
        if not runs and png is None:
            return None
        rows = [(r.get("run"), r.get("video_seed"), r.get("status"), _num(r.get("best_cost"), 4), _num(r.get("best_violation")),
                 _num(r.get("evaluations")), _num(r.get("success_rate"), 2), r.get("reason", "")) for r in runs]
        return self._section("optimization", "Optimization", png,
                  el("p", "Best cost per iteration of each run (one per retained video), feasible share of the "
                     "population below.", class_="small meta") if png is not None else None,
                  table(("run", "video", "status", "best cost", "best violation", "evaluations", "success", "why not"), rows,
                        numeric=(0, 1, 3, 4, 5, 6)) if rows else None)

    @functools.cached_property
    def _runs(self) -> list[dict[str, Any]]:
        """The optimizer stage's run records, read once for the sections that show them."""
        folder = self.dir / "optimizer"
        records = [_json(p) for p in sorted(folder.glob("run_[0-9][0-9][0-9].json"))] if folder.is_dir() else []
        return [r for r in records if isinstance(r, dict)]

    def render(self) -> str:
        sections = [s for s in (self.task_section(), self.success_section(), self.rollouts_section(), self.videos_section(),
                                self.tracks_section(), self.reference_section(), self.optimization_section()) if s is not None]
        nav = el("nav", [link(f"#{key}", title) for key, title in self.contents], class_="small")
        title = f"{self.manifest.get('pipeline', 'run')} · {self.task.get('name', '')} · caster run report"
        return page(title, self.header(), nav, sections,
                    el("footer", el("p", f"caster report of {self.dir.name}", class_="small meta")))


def _remove_stale(folder: Path, keep: Sequence[Path]) -> None:
    """Delete the mp4s under ``folder`` that this report no longer references."""
    wanted = {p.resolve() for p in keep}
    for old in folder.rglob("*.mp4") if folder.is_dir() else ():
        if old.resolve() not in wanted:
            old.unlink()


def write_run_report(run_dir: Path, *, transcoder: Transcoder | None = None, bench_page: Path | None = None) -> Report:
    """Write ``run_dir/report.html`` and its videos in ``run_dir/report/``; returns what was
    written. ``transcoder`` (default: a fresh :class:`~.h264.Transcoder`) makes the videos;
    ``bench_page`` is the bench report to link back to (default: the one two folders up, when
    it exists)."""
    from caster_core.pipeline.rundir import write_text

    run_dir = Path(run_dir)
    if bench_page is None and (run_dir.parent.parent / "results.json").is_file():
        bench_page = run_dir.parent.parent / HTML_NAME
        bench_page = bench_page if bench_page.is_file() else None
    body = _Page(run_dir, transcoder or Transcoder(), bench_page)
    text = body.render()
    write_text(run_dir / HTML_NAME, text)
    _remove_stale(run_dir / ASSETS, body.written)
    return Report("run", run_dir / HTML_NAME, tuple(body.written))
