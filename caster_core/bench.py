"""The benchmark: every method on every task, the paper's Table I (and, on request, Table II).

For each task (outer loop) and method (inner loop) :func:`run_bench` loads
``<pipelines_dir>/<method>.yaml`` with the overrides ``task=<task>`` (plus the profile and the
quick settings, :func:`method_overrides`) and runs it into ``<out>/<task>/<method>/``.

Every method of a task sees the **same videos**: once the task's first method has run, its
``observation.*`` files and the folders of the stages up to the tracker (:data:`SHARED_STAGES`)
are copied into the next method's run directory, which then runs with ``resume=True``. The
runner's cache keys hold each stage's plugin fingerprint and the content hashes of its inputs,
so the copied items are read back, not recomputed; that is checked after the run (the stage's
``computed`` count must be 0), and a mismatch is an error rather than different videos.

Results: ``results.json``, ``results.csv`` (one row per task and method), ``results.md`` (rows
tasks, columns methods, cells ``mean ± SE`` in percent, a final ``overall`` row) and
``results.png`` (bars per method, grouped by task). :func:`run_profiles` repeats the bench per
video-generator profile and writes the Table II analog, ``profiles.json/.csv/.md``.
"""

from __future__ import annotations

import csv
import difflib
import functools
import gc
import io
import json
import math
import os
import shutil
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from caster_core import logs
from caster_core.errors import BadInputError, CasterError, StageError, UnknownPluginError
from caster_core.evaluation import RunOutcome, Summary, TaskAggregate, summarize, summarize_tasks
from caster_core.failures import CATEGORIES
from caster_core.logs import get_logger
from caster_core.pipeline.progress import NoProgress, Progress
from caster_core.pipeline.rundir import ANSWERS, TEMP_PREFIX, read_json, write_json, write_text
from caster_core.pipeline.spec import ResolvedPipeline, load_pipeline
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.yamlio import load_yaml

__all__ = [
    "DEFAULT_METHODS",
    "PAPER_SUITE",
    "QUICK_ITERATIONS",
    "QUICK_SETTINGS",
    "SHARED_STAGES",
    "BenchResult",
    "MethodResult",
    "ProfileStudy",
    "default_tasks",
    "method_overrides",
    "run_bench",
    "run_profiles",
    "write_profiles",
    "write_results",
]

DEFAULT_METHODS: tuple[str, ...] = ("retarget", "mimic", "caster")
"""The methods of the paper, in the order of its tables."""

PAPER_SUITE = "paper"
"""The task suite whose tasks are the default of ``caster bench``."""

SHARED_STAGES: tuple[str, ...] = ("segmenter", "video_generator", "validator", "depth_estimator", "tracker")
"""Stages whose results the methods of a task share (in the runner's order)."""

QUICK_SETTINGS: tuple[str, ...] = ("num_videos=8", "transfer.runs=3", "transfer.executions=1")
"""The overrides of ``--quick``; an optimizer with an ``iterations`` field also gets
:data:`QUICK_ITERATIONS`."""

QUICK_ITERATIONS = 3


@dataclass(frozen=True)
class MethodResult:
    """One method on one task. ``status``: ``finished`` (run now), ``read back`` (a finished run
    directory, with ``--resume``) or ``failed`` (a stage failed: every run counts as a run
    without trajectory, ``error`` says why). ``videos``/``valid_videos``: generated videos and
    those the validator kept (None when the stage did not finish)."""

    task: str
    method: str
    run_dir: Path
    summary: Summary
    duration_s: float
    status: str
    videos: int | None
    valid_videos: int | None
    shared_from: str | None = None
    error: str | None = None
    failures: dict[str, int] | None = None
    stage_s: dict[str, float] | None = None  # seconds per pipeline stage, from the run's summary.json

    def to_dict(self) -> dict[str, Any]:
        s = self.summary
        return {
            "mean": s.mean, "standard_error": s.standard_error, "run_scores": list(s.run_scores), "num_runs": s.num_runs,
            "num_executions": s.num_executions, "num_without_trajectory": s.num_without_trajectory,
            "duration_s": round(self.duration_s, 3), "status": self.status, "videos": self.videos,
            "valid_videos": self.valid_videos, "videos_shared_from": self.shared_from, "error": self.error,
            "failures": self.failures, "stage_s": self.stage_s, "run_dir": str(self.run_dir),
        }


@dataclass(frozen=True)
class BenchResult:
    """Every (task, method) result, the per-method aggregates over tasks and the files written."""

    out: Path
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    profile: str | None
    quick: bool
    cells: dict[tuple[str, str], MethodResult]
    overall: dict[str, TaskAggregate]
    pieces: tuple[dict[str, Any], ...] = ()  # the invocations that ran something here: wall_s, jobs, runs
    files: tuple[Path, ...] = ()

    def cell(self, task: str, method: str) -> MethodResult:
        return self.cells[(task, method)]

    @property
    def wall_s(self) -> float:
        """The bench's wall-clock time: the sum over its pieces."""
        return sum(float(p["wall_s"]) for p in self.pieces)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": 1, "tasks": list(self.tasks), "methods": list(self.methods), "profile": self.profile,
            "quick": self.quick, "wall_s": round(self.wall_s, 3), "pieces": list(self.pieces),
            "results": {t: {m: self.cells[(t, m)].to_dict() for m in self.methods} for t in self.tasks},
            "overall": {m: {k: v for k, v in agg.to_dict().items() if k != "tasks"} for m, agg in self.overall.items()},
        }


@dataclass(frozen=True)
class ProfileStudy:
    """The Table II analog: one :class:`BenchResult` per video-generator profile."""

    out: Path
    profiles: tuple[str, ...]
    benches: dict[str, BenchResult]
    files: tuple[Path, ...] = field(default=())

    def valid_videos(self, profile: str) -> tuple[int, int]:
        """(videos the validator kept, videos generated) over the profile's tasks."""
        bench = self.benches[profile]
        valid = total = 0
        for task in bench.tasks:
            first = bench.cells[(task, bench.methods[0])]
            valid += first.valid_videos or 0
            total += first.videos or 0
        return valid, total

    def to_dict(self) -> dict[str, Any]:
        table: dict[str, Any] = {}
        for p in self.profiles:
            bench = self.benches[p]
            valid, total = self.valid_videos(p)
            table[p] = {
                "valid_videos": valid, "total_videos": total,
                "tasks": {t: {"valid_videos": bench.cells[(t, bench.methods[0])].valid_videos,
                              "total_videos": bench.cells[(t, bench.methods[0])].videos} for t in bench.tasks},
                "methods": {m: {k: v for k, v in agg.to_dict().items() if k != "tasks"} for m, agg in bench.overall.items()},
                "results": str(bench.out / "results.json"),
            }
        first = self.benches[self.profiles[0]]
        return {"format": 1, "profiles": list(self.profiles), "tasks": list(first.tasks), "methods": list(first.methods),
                "table": table}


# --- inputs ----------------------------------------------------------------------------------


def default_tasks(registry: Registry) -> tuple[str, ...]:
    """Every task of the installed ``paper`` suite, in the suite's order."""
    if PAPER_SUITE not in registry.names(Kind.TASK_SUITE):
        raise UnknownPluginError(f"the task suite '{PAPER_SUITE}' is not installed, so there are no default tasks",
                                 "pip install -e plugins/caster-tasks, or name the tasks with --tasks a,b")
    return tuple(registry.create(Kind.TASK_SUITE, PAPER_SUITE).names())


def _method_file(pipelines_dir: Path, method: str) -> Path:
    path = pipelines_dir / f"{method}.yaml"
    if path.is_file():
        return path
    known = sorted(p.stem for p in pipelines_dir.glob("*.yaml"))
    close = difflib.get_close_matches(method, known, n=1, cutoff=0.5)
    hint = (f"did you mean '{close[0]}'? " if close else "") + (
        f"methods are the pipeline files of {pipelines_dir}: {', '.join(known)}" if known else f"{pipelines_dir} has no *.yaml")
    raise BadInputError(f"unknown method '{method}': no {path}", hint)


def _check_tasks(tasks: Sequence[str], registry: Registry) -> None:
    from caster_core.tasks import task_names

    names = task_names(registry)
    for task in tasks:
        if task not in names:
            close = difflib.get_close_matches(task, list(names), n=1, cutoff=0.5)
            hint = (f"did you mean '{close[0]}'? " if close else "") + (
                f"installed tasks: {', '.join(sorted(names))}" if names else "no task suite is installed")
            raise UnknownPluginError(f"unknown task '{task}'", hint)


def method_overrides(path: Path, task: str, registry: Registry, *, profile: str | None = None, quick: bool = False) -> list[str]:
    """The ``--set`` overrides the bench applies to the method file ``path``: the task, the
    video generator's ``profile``, and with ``quick`` :data:`QUICK_SETTINGS` plus
    ``stages.optimizer.iterations`` where the method's optimizer has that field."""
    overrides = [f"task={task}"]
    stages = load_yaml(path).get("stages") or {}
    if profile is not None:
        generator = (stages.get("video_generator") or {}).get("plugin")
        if generator is None:
            raise BadInputError(f"--profile {profile}: {path} has no video_generator stage", "drop --profile")
        if "profile" not in registry.get(Kind.VIDEO_GENERATOR, str(generator)).config.model_fields:
            raise BadInputError(f"--profile {profile}: the video generator '{generator}' of {path} has no profile setting",
                                "profiles are a setting of the scripted video generator; drop --profile")
        overrides.append(f"stages.video_generator.profile={profile}")
    if quick:
        overrides += QUICK_SETTINGS
        optimizer = (stages.get("optimizer") or {}).get("plugin")
        if optimizer is not None and "iterations" in registry.get(Kind.OPTIMIZER, str(optimizer)).config.model_fields:
            overrides.append(f"stages.optimizer.iterations={QUICK_ITERATIONS}")
    return overrides


def _load(pipelines_dir: Path, method: str, task: str, registry: Registry, profile: str | None, quick: bool) -> ResolvedPipeline:
    path = _method_file(pipelines_dir, method)
    return load_pipeline(path, registry, method_overrides(path, task, registry, profile=profile, quick=quick))


def _shared_stages(first: ResolvedPipeline, other: ResolvedPipeline, methods: tuple[str, str]) -> tuple[str, ...]:
    """The stages ``other`` can take from ``first``: each of :data:`SHARED_STAGES` configured
    alike in both, as long as every earlier one is too. The video generator and what its cache
    key depends on (task, clock, the video seeds, observation or the twin that renders it)
    must agree, or the methods would not see the same videos."""
    a, b = first.to_data(), other.to_data()
    if a["stages"].get("video_generator") is None:
        return ()
    for key in ("task", "num_videos", "first_video_seed", "clock", "observation"):
        if a.get(key) != b.get(key):
            raise BadInputError(f"methods {methods[0]} and {methods[1]} would not see the same videos: their pipelines differ in {key}",
                                "the methods of a bench share the videos of each task; make their pipelines agree")
    for key in ("video_generator", *(("simulator",) if a.get("observation") is None else ())):
        if a["stages"].get(key) != b["stages"].get(key):
            raise BadInputError(f"methods {methods[0]} and {methods[1]} would not see the same videos: their pipelines differ in stages.{key}",
                                "the methods of a bench share the videos of each task; make their pipelines agree")
    shared = []
    for key in SHARED_STAGES:
        if a["stages"].get(key) != b["stages"].get(key):
            break
        if key in a["stages"]:
            shared.append(key)
    return tuple(shared)


# --- run directories -------------------------------------------------------------------------


def _normalized(data: Any) -> Any:
    return json.loads(json.dumps(data, default=str))


def _finished(run_dir: Path, resolved: ResolvedPipeline) -> dict[str, Any] | None:
    """The summary of a finished run of exactly this spec in ``run_dir``, else None."""
    try:
        summary = read_json(run_dir / "summary.json")
        manifest = read_json(run_dir / "manifest.json")
        spec = yaml.safe_load((run_dir / "spec.yaml").read_text(encoding="utf-8"))
    except (OSError, ValueError, yaml.YAMLError):
        return None
    if "transfer" not in summary or manifest.get("status") != "finished" or spec != _normalized(resolved.to_data()):
        return None
    return summary


def _stage_stats(run_dir: Path) -> dict[str, Any]:
    try:
        return read_json(run_dir / "manifest.json").get("stages", {})
    except (OSError, ValueError):
        return {}


def _row(*cells: object) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _copy_shared(source: Path, target: Path, stages: Sequence[str]) -> list[str]:
    """Copy ``observation.*``, the model answers (``answers/``, :mod:`caster_core.chat`) and the
    finished ``stages`` of ``source`` into ``target``; returns the stages copied."""
    finished = _stage_stats(source)
    copied = []
    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob("observation.*")):
        shutil.copy2(path, target / path.name)
    if (source / ANSWERS).is_dir():  # a request asked again gets the first method's answer
        shutil.copytree(source / ANSWERS, target / ANSWERS, dirs_exist_ok=True, ignore=shutil.ignore_patterns(f"{TEMP_PREFIX}*"))
    for stage in stages:
        if finished.get(stage, {}).get("status") != "finished" or not (source / stage).is_dir():
            continue
        shutil.copytree(source / stage, target / stage, dirs_exist_ok=True, ignore=shutil.ignore_patterns(f"{TEMP_PREFIX}*"))
        copied.append(stage)
    return copied


def _check_reused(run_dir: Path, stages: Sequence[str], task: str, method: str, source: str) -> None:
    stats = _stage_stats(run_dir)
    for stage in stages:
        computed = stats.get(stage, {}).get("computed")
        if computed:
            raise CasterError(
                f"{task}/{method}: stage '{stage}' computed {computed} item(s) instead of reusing those of {source}, "
                "so the methods no longer share the same videos",
                f"the pipelines must agree on every stage up to the tracker; remove {run_dir} and rerun with --resume",
            )


def _video_counts(run_dir: Path, resolved: ResolvedPipeline) -> tuple[int | None, int | None]:
    """(videos generated, videos the validator kept) as the run directory has them."""
    from caster_core.pipeline.artifacts import load_verdict
    from caster_core.pipeline.runner import seed_item

    stats = _stage_stats(run_dir)
    if stats.get("video_generator", {}).get("status") != "finished":
        return None, None
    spec = resolved.spec
    total = spec.num_videos
    if resolved.stage("validator") is None:
        return total, total
    if stats.get("validator", {}).get("status") != "finished":
        return total, None
    seeds = range(spec.first_video_seed, spec.first_video_seed + total)
    return total, sum(load_verdict(run_dir / "validator", seed_item(s)).passed for s in seeds)


def _summary_of(transfer: dict[str, Any], task: str) -> Summary:
    return Summary(task=task, run_scores=tuple(float(s) for s in transfer["run_scores"]), mean=float(transfer["mean"]),
                   standard_error=float(transfer["standard_error"]), num_executions=int(transfer["num_executions"]),
                   num_without_trajectory=int(transfer["num_without_trajectory"]))


# --- the bench -------------------------------------------------------------------------------


def _inputs(methods: Sequence[str], tasks: Sequence[str], pipelines_dir: Path,
            registry: Registry) -> tuple[tuple[str, ...], tuple[str, ...], Path]:
    """The methods and tasks without repeats (no tasks: :func:`default_tasks`), each checked."""
    methods = tuple(dict.fromkeys(methods))
    if not methods:
        raise BadInputError("no method to run", f"name methods with --methods, e.g. {','.join(DEFAULT_METHODS)}")
    pipelines_dir = Path(pipelines_dir)
    if not pipelines_dir.is_dir():
        raise BadInputError(f"pipelines folder {pipelines_dir} not found",
                            "run from the repository root (it has pipelines/) or pass --pipelines DIR")
    for method in methods:
        _method_file(pipelines_dir, method)
    tasks = tuple(dict.fromkeys(tasks)) or default_tasks(registry)
    _check_tasks(tasks, registry)
    return methods, tasks, pipelines_dir


def _check_out(out: Path, tasks: Sequence[str], methods: Sequence[str], resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise BadInputError(f"--out {out} is a file", "choose a folder for the bench")
    if resume:
        return
    for task in tasks:
        for method in methods:
            run_dir = out / task / method
            if run_dir.is_dir() and any(run_dir.iterdir()):
                raise BadInputError(f"{run_dir} already holds a run", "pass --resume to continue the bench, or choose another --out")


@dataclass(frozen=True)
class _TaskJob:
    """One task's methods, in order, as a worker process receives them (all plain data)."""

    task: str
    methods: tuple[str, ...]
    out: Path
    pipelines_dir: Path
    profile: str | None
    quick: bool
    resume: bool
    first_number: int  # cells before this task's, for the "run i/n" of the log
    total: int
    log_settings: tuple[str, bool | None] | None


def _shared_plans(plans: dict[tuple[str, str], ResolvedPipeline], task: str,
                  methods: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Method -> the stages it takes from the task's first method (checked to agree)."""
    first = plans[(task, methods[0])]
    return {m: _shared_stages(first, plans[(task, m)], (methods[0], m)) for m in methods[1:]}


@functools.cache
def _worker_registry(log_settings: tuple[str, bool | None] | None) -> Registry:
    """A worker process's plugins, discovered (and its logging configured) once per process."""
    if log_settings is not None:
        logs.configure(*log_settings)
    return Registry.discover()


def _run_task(job: _TaskJob, registry: Registry | None = None, progress: Progress | None = None,
              plans: dict[tuple[str, str], ResolvedPipeline] | None = None) -> list[MethodResult]:
    """Every method of ``job.task`` in order; in a worker process (no ``registry``) the plugins
    are discovered, logging configured like the parent's and the specs loaded again."""
    from caster_core.pipeline.runner import run_pipeline

    if registry is None:
        registry = _worker_registry(job.log_settings)
    if plans is None:
        plans = {(job.task, m): _load(job.pipelines_dir, m, job.task, registry, job.profile, job.quick) for m in job.methods}
    shared = _shared_plans(plans, job.task, job.methods)
    progress = progress or NoProgress()
    log = get_logger(bench=job.out.name)
    task, methods, out, resume = job.task, job.methods, job.out, job.resume
    cells: list[MethodResult] = []
    for m_index, method in enumerate(methods):
        number = f"{job.first_number + m_index + 1}/{job.total}"
        resolved, run_dir = plans[(task, method)], out / task / method
        source = methods[0] if m_index else None
        log.info("bench run started", task=task, method=method, run=number)
        start = time.perf_counter()
        error = None
        summary = _finished(run_dir, resolved) if resume else None
        if summary is not None:
            status, duration = "read back", float(summary.get("duration_s") or 0.0)
        else:
            copied: list[str] = []
            if source is not None:
                copied = _copy_shared(out / task / source, run_dir, shared[method])
            try:
                summary = run_pipeline(resolved, registry, run_dir, resume=resume or source is not None,
                                       progress=progress).summary
                status = "finished"
            except StageError as exc:
                status, error = "failed", exc.message
                log.warning("bench run failed", task=task, method=method, error=exc.message)
            gc.collect()  # what the run held (a decoded video, the twins) goes before the next run, not whenever
            if source is not None:
                _check_reused(run_dir, copied, task, method, source)
            duration = time.perf_counter() - start
        stage_s = None
        if summary is not None:
            result = _summary_of(summary["transfer"], task)
            failures = summary["transfer"].get("failures")
            stage_s = {k: float(v.get("duration_s") or 0.0) for k, v in (summary.get("stages") or {}).items()}
        else:
            result = summarize([RunOutcome(None, f"the run failed: {error}")] * resolved.spec.transfer.runs, task)
            failures = {"no_trajectory": resolved.spec.transfer.runs}
        videos, valid = _video_counts(run_dir, resolved)
        cells.append(MethodResult(task, method, run_dir, result, duration, status, videos, valid, source, error,
                                  failures, stage_s))
        log.info("bench run finished", task=task, method=method, run=number, status=status,
                 success=f"{100 * result.mean:.1f} ± {100 * result.standard_error:.1f} %",
                 valid_videos=f"{valid}/{videos}", duration_s=round(duration, 3))
    return cells


def run_bench(
    methods: Sequence[str] = DEFAULT_METHODS,
    tasks: Sequence[str] = (),
    out: Path = Path("bench"),
    *,
    profile: str | None = None,
    quick: bool = False,
    resume: bool = False,
    registry: Registry,
    progress: Progress | None = None,
    pipelines_dir: Path = Path("pipelines"),
    jobs: int | None = None,
    executor: str = "local",
    executor_settings: Mapping[str, Any] | None = None,
) -> BenchResult:
    """Run every method on every task into ``out/<task>/<method>/`` (module docstring) and write
    ``out/results.json/.csv/.md/.png``. ``tasks`` empty: :func:`default_tasks`. With
    ``resume``, a finished run directory of the same spec is read back and an interrupted one
    continued. A stage that fails counts every run of that method on that task as a run without
    trajectory; bad input and Ctrl-C stop the bench.

    The tasks are the work items of the Executor plugin ``executor`` (configured by
    ``executor_settings``; ``jobs`` sets its ``max_workers``, 0 = its default), a task's
    methods in order in one item (they share its videos). With ``local`` and ``jobs`` unset or
    1 the tasks run in this process; otherwise in worker processes, which find their plugins
    as ``caster`` does (:meth:`Registry.discover`, once per worker process), log as this
    process is configured to and show no progress bars. An item started again (its worker
    died) reads back the cells it had finished. Every task's result is the same as in this
    process."""
    if jobs is not None and jobs < 0:
        raise BadInputError(f"--jobs {jobs} is not a number of worker processes", "use 1 (in this process), more, or 0 for one per CPU core")
    settings = dict(executor_settings or {})
    if jobs:
        settings["max_workers"] = jobs
    elif executor == "local":
        settings.setdefault("max_workers", 1 if jobs is None else os.cpu_count() or 1)
    pool = registry.create(Kind.EXECUTOR, executor, settings)
    workers = pool.max_workers  # a cluster given by address is reached here, before anything runs
    in_process = executor == "local" and workers <= 1
    methods, tasks, pipelines_dir = _inputs(methods, tasks, pipelines_dir, registry)
    out = Path(out)
    _check_out(out, tasks, methods, resume)
    # Every spec is validated, and the methods checked to share videos, before anything runs.
    plans = {(t, m): _load(pipelines_dir, m, t, registry, profile, quick) for t in tasks for m in methods}
    for t in tasks:
        _shared_plans(plans, t, methods)

    progress = progress or NoProgress()
    # _check_out left every run directory empty unless resuming, so a worker's item may always
    # resume: one started again after its worker died then reads back what it finished.
    jobs_list = [_TaskJob(task, methods, out, pipelines_dir, profile, quick, resume or not in_process, t_index * len(methods),
                          len(tasks) * len(methods), logs.current_settings())
                 for t_index, task in enumerate(tasks)]
    started = time.perf_counter()
    if in_process:
        per_task = [_run_task(job, registry, progress, {k: v for k, v in plans.items() if k[0] == job.task}) for job in jobs_list]
    else:
        per_task = pool.map(_run_task, jobs_list)
    piece = {"wall_s": round(time.perf_counter() - started, 3), "jobs": workers, "executor": executor,
             "runs": sum(c.status != "read back" for cells_ in per_task for c in cells_)}
    cells = {(c.task, c.method): c for task_cells in per_task for c in task_cells}
    pieces = (*_earlier_pieces(out), piece) if piece["runs"] else _earlier_pieces(out)
    overall = {m: summarize_tasks([cells[(t, m)].summary for t in tasks]) for m in methods}
    bench = BenchResult(out, tasks, methods, profile, quick, cells, overall, pieces)
    files = write_results(bench)
    get_logger(bench=out.name).info("bench finished", out=str(out), results=str(out / "results.md"), wall_s=piece["wall_s"])
    return BenchResult(out, tasks, methods, profile, quick, cells, overall, pieces, tuple(files))


def _earlier_pieces(out: Path) -> tuple[dict[str, Any], ...]:
    """The pieces an earlier invocation recorded in ``out/results.json`` (none without one)."""
    path = out / "results.json"
    if not path.is_file():
        return ()
    try:
        return tuple(read_json(path).get("pieces") or ())
    except (ValueError, OSError, AttributeError):
        return ()


# --- results ---------------------------------------------------------------------------------


def percent(mean: float, se: float) -> str:
    """A success rate as Table I writes it: ``mean ± se`` in percent, one decimal."""
    return f"{100 * mean:.1f} ± {100 * se:.1f}"


def _csv(rows: Sequence[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def _time_table(bench: BenchResult) -> list[str]:
    """results.md's time section: minutes per task and method, and per stage over the methods."""
    stages = [k for k in ("video_generator", "validator", "depth_estimator", "tracker", "feature_extractor", "optimizer")
              if any((c.stage_s or {}).get(k) for c in bench.cells.values())]
    total = sum(c.duration_s for c in bench.cells.values())
    pieces = ", ".join(f"{p['wall_s'] / 60:.1f} min ({p['runs']} runs, {p['jobs']} job{'s' if p['jobs'] > 1 else ''}"
                       f"{'' if p.get('executor', 'local') == 'local' else ' on ' + p['executor']})" for p in bench.pieces)
    lines = [f"Wall clock: {bench.wall_s / 60:.1f} min, the sum of the invocations that ran something here"
             + (f": {pieces}." if pieces else " (none recorded)."), "",
             f"Run time: {total / 60:.1f} min in all. Each run's own time, so with several jobs the runs overlap and "
             "add up to more than the wall clock. The stage columns add up the "
             "methods' stages (a stage a method took from the first method's run costs it nothing).", "",
             "| task | " + " | ".join(bench.methods) + " | " + " | ".join(stages) + " |",
             "|" + "---|" * (1 + len(bench.methods) + len(stages))]
    for task in (*bench.tasks, None):
        cells = [c for c in bench.cells.values() if task is None or c.task == task]
        per_method = [sum(c.duration_s for c in cells if c.method == m) for m in bench.methods]
        per_stage = [sum((c.stage_s or {}).get(k, 0.0) for c in cells) for k in stages]
        lines.append(f"| {task or 'all'} | " + " | ".join(f"{s / 60:.1f}" for s in per_method + per_stage) + " |")
    return lines


def write_results(bench: BenchResult) -> list[Path]:
    """``results.json/.csv/.md/.png`` in ``bench.out``, each written atomically."""
    from caster_core import plots

    out = bench.out
    write_json(out / "results.json", bench.to_dict())
    columns = ["task", "method", "mean", "standard_error", "num_runs", "num_executions", "num_without_trajectory",
               "videos", "valid_videos", "duration_s", "status", "run_scores", "error"]
    rows: list[list[Any]] = [columns]
    for task in bench.tasks:
        for method in bench.methods:
            d = bench.cell(task, method).to_dict()
            d["run_scores"] = " ".join(f"{s:g}" for s in d["run_scores"])
            rows.append([task, method] + ["" if d[c] is None else d[c] for c in columns[2:]])
    write_text(out / "results.csv", _csv(rows))

    heading = "| task | " + " | ".join(bench.methods) + " |"
    lines = [
        "# Benchmark results", "",
        "Success rate in percent, mean ± standard error over the optimization runs of each task "
        f"(docs/evaluation.md). Profile: {bench.profile or 'as in the pipelines'}; quick: {'yes' if bench.quick else 'no'}.", "",
        heading, "|" + "---|" * (len(bench.methods) + 1),
    ]
    for task in bench.tasks:
        lines.append(f"| {task} | " + " | ".join(
            percent(bench.cell(task, m).summary.mean, bench.cell(task, m).summary.standard_error)
            + (" (failed)" if bench.cell(task, m).status == "failed" else "") for m in bench.methods) + " |")
    lines.append("| overall | " + " | ".join(percent(bench.overall[m].mean, bench.overall[m].standard_error) for m in bench.methods) + " |")
    lines += ["", "Overall: every run of every task pooled. Mean of the task means: "
              + ", ".join(f"{m} {100 * bench.overall[m].mean_of_task_means:.1f}" for m in bench.methods) + "."]
    pooled = {m: Counter() for m in bench.methods}
    for (_, method), cell in bench.cells.items():
        pooled[method].update(cell.failures or {})
    stages = [c for c in (*CATEGORIES[1:], "no_trajectory") if any(pooled[m][c] for m in bench.methods)]
    if any(cell.failures for cell in bench.cells.values()):
        lines += ["", "Executions by the stage they failed at, every task pooled (caster_core.failures; "
                  "no_trajectory counts runs):", "",
                  _row("method", "success", *stages), "|" + "---|" * (len(stages) + 2)]
        lines += [_row(m, pooled[m]["success"], *(pooled[m][c] for c in stages)) for m in bench.methods]
        lines += ["", "The same per task:", "", _row("task", "method", "success", *stages), "|" + "---|" * (len(stages) + 3)]
        for task in bench.tasks:
            for m in bench.methods:
                counts = Counter(bench.cell(task, m).failures or {})
                lines.append(_row(task, m, counts["success"], *(counts[c] for c in stages)))
    lines += ["", *_time_table(bench)]
    failed = [c for c in bench.cells.values() if c.status == "failed"]
    if failed:
        lines += ["", "Failed runs (every run counted as a run without trajectory):", ""]
        lines += [f"- {c.task}/{c.method}: {c.error}" for c in failed]
    write_text(out / "results.md", "\n".join(lines) + "\n")

    groups = [*bench.tasks, "overall"]
    values = np.array([[bench.cell(t, m).summary.mean for m in bench.methods] for t in bench.tasks]
                      + [[bench.overall[m].mean for m in bench.methods]])
    errors = np.array([[bench.cell(t, m).summary.standard_error for m in bench.methods] for t in bench.tasks]
                      + [[bench.overall[m].standard_error for m in bench.methods]])
    width = max(1000, min(3000, 120 * len(groups) * max(1, math.ceil(len(bench.methods) / 3))))
    image = plots.bar_chart(groups, bench.methods, values, errors, title="success rate (mean ± SE over runs)",
                            y_label="success", size=(width, 500))
    plots.save_png(out / "results.png", image)
    return [out / f"results.{ext}" for ext in ("json", "csv", "md", "png")]


def run_profiles(
    profiles: Sequence[str],
    methods: Sequence[str] = DEFAULT_METHODS,
    tasks: Sequence[str] = (),
    out: Path = Path("bench"),
    *,
    quick: bool = False,
    resume: bool = False,
    registry: Registry,
    progress: Progress | None = None,
    pipelines_dir: Path = Path("pipelines"),
    jobs: int | None = None,
    executor: str = "local",
    executor_settings: Mapping[str, Any] | None = None,
) -> ProfileStudy:
    """The Table II analog: :func:`run_bench` (with ``jobs`` and the executor) once per video-generator profile, into
    ``out/profiles/<profile>/``, then ``out/profiles.json/.csv/.md``: per profile the videos the
    validator kept out of those generated, and each method's success over the tasks."""
    profiles = tuple(dict.fromkeys(profiles))
    if not profiles:
        raise BadInputError("--profiles names no profile", "for example --profiles ideal,typical,poor")
    methods, tasks, pipelines_dir = _inputs(methods, tasks, pipelines_dir, registry)
    for p in profiles:  # every profile's specs and folders are checked before anything runs
        _check_out(Path(out) / "profiles" / p, tasks, methods, resume)
        for m in methods:
            _load(pipelines_dir, m, tasks[0], registry, p, quick)
    benches = {p: run_bench(methods, tasks, Path(out) / "profiles" / p, profile=p, quick=quick, resume=resume,
                            registry=registry, progress=progress, pipelines_dir=pipelines_dir, jobs=jobs,
                            executor=executor, executor_settings=executor_settings) for p in profiles}
    study = ProfileStudy(Path(out), profiles, benches)
    files = write_profiles(study)
    return ProfileStudy(Path(out), profiles, benches, tuple(files))


def write_profiles(study: ProfileStudy) -> list[Path]:
    """``profiles.json/.csv/.md`` in ``study.out``, each written atomically."""
    out = study.out
    write_json(out / "profiles.json", study.to_dict())
    methods = study.benches[study.profiles[0]].methods
    rows: list[list[Any]] = [["profile", "valid_videos", "total_videos",
                              *(f"{m}_{k}" for m in methods for k in ("mean", "standard_error"))]]
    lines = [
        "# Video-generator profiles", "",
        "Valid videos: those the validator kept, over every task. Success in percent, mean ± standard error "
        "over every run of every task.", "",
        "| profile | valid videos | " + " | ".join(methods) + " |", "|" + "---|" * (len(methods) + 2),
    ]
    for p in study.profiles:
        valid, total = study.valid_videos(p)
        overall = study.benches[p].overall
        rows.append([p, valid, total, *(v for m in methods for v in (overall[m].mean, overall[m].standard_error))])
        lines.append(f"| {p} | {valid}/{total} | " + " | ".join(percent(overall[m].mean, overall[m].standard_error) for m in methods) + " |")
    write_text(out / "profiles.csv", _csv(rows))
    write_text(out / "profiles.md", "\n".join(lines) + "\n")
    return [out / f"profiles.{ext}" for ext in ("json", "csv", "md")]
