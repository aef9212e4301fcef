"""``caster bench``: every method on every task, the results table (docs/bench.md); with
``--eval-world ENGINE`` also every executed trajectory run again in another simulator
(:mod:`caster_core.transfer_gap`)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from caster_core.cli.main import state
from caster_core.errors import BadInputError


def _names(value: str, option: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise BadInputError(f"{option} names nothing", f"give comma-separated names, e.g. {option} a,b")
    return names


def bench(
    ctx: typer.Context,
    tasks: str | None = typer.Option(None, "--tasks", help="Comma-separated tasks (default: every task of the paper suite)."),
    methods: str = typer.Option("retarget,mimic,caster", "--methods", help="Comma-separated methods: pipeline files <method>.yaml."),
    profile: str | None = typer.Option(None, "--profile", help="Video-generator profile of every method (default: the pipelines')."),
    profiles: str | None = typer.Option(None, "--profiles", help="Comma-separated profiles: run the bench once per profile (Table II)."),
    quick: bool = typer.Option(False, "--quick", help="Small budget: 8 videos, 3 runs, 1 execution each, 3 optimizer iterations."),
    resume: bool = typer.Option(False, "--resume", help="Read back finished runs and continue interrupted ones."),
    out: Path = typer.Option(Path("bench"), "--out", help="Bench folder: <task>/<method>/ run directories and results.*."),
    pipelines: Path | None = typer.Option(None, "--pipelines", help="Folder of the method files (default: ./pipelines)."),
    jobs: int | None = typer.Option(None, "--jobs", help="Tasks run at once (0 = one per CPU core, or the Ray cluster's CPUs), each in "
                                    "its own worker process (its methods in order), with the same results; up to about 2 GB of memory "
                                    "per job. Default: 1 with the local executor."),
    executor: str = typer.Option("local", "--executor", help="Executor plugin that runs the tasks: local (processes of this "
                                 "machine) or ray (a Ray cluster; docs/scaling.md)."),
    executor_set: list[str] = typer.Option([], "--executor-set", help="KEY=VALUE for the executor's config (repeatable), "
                                           "e.g. address=HOST:6379."),
    eval_world: str | None = typer.Option(
        None, "--eval-world",
        help="Also execute every trajectory in this simulator plugin (e.g. pybullet), in the same evaluation worlds; "
             "writes transfer_<name>.md/.json with the transfer gap per method.",
    ),
) -> None:
    """Run every method on every task with the same videos; write the results table (Table I)."""
    from caster_core.bench import run_bench, run_profiles
    from caster_core.cli.videos import parse_settings
    from caster_core.pipeline.progress import NoProgress, RichProgress

    if pipelines is None:
        pipelines = Path.cwd() / "pipelines"
        if not pipelines.is_dir():
            raise BadInputError(f"no pipelines folder in {Path.cwd()}",
                                "run from the caster repository root (it has pipelines/), or pass --pipelines DIR")
    if profile is not None and profiles is not None:
        raise BadInputError("--profile and --profiles exclude each other", "--profiles runs the bench once per profile it names")
    registry = state(ctx).registry
    if eval_world is not None:
        from caster_core.plugin import Kind

        if profiles is not None:
            raise BadInputError("--eval-world and --profiles exclude each other", "run the profile study without it")
        if eval_world not in registry.names(Kind.SIMULATOR):
            raise BadInputError(f"--eval-world: no simulator plugin named '{eval_world}'",
                                f"installed simulators: {', '.join(sorted(registry.names(Kind.SIMULATOR)))}")
    chosen_tasks = _names(tasks, "--tasks") if tasks is not None else []
    chosen_methods = _names(methods, "--methods")
    progress = RichProgress() if sys.stderr.isatty() else NoProgress()
    if profiles is not None:
        study = run_profiles(_names(profiles, "--profiles"), chosen_methods, chosen_tasks, out, quick=quick, resume=resume,
                             registry=registry, progress=progress, pipelines_dir=pipelines, jobs=jobs,
                             executor=executor, executor_settings=parse_settings(executor_set))
        typer.echo((out / "profiles.md").read_text(encoding="utf-8"), nl=False)
        typer.echo(f"results: {', '.join(str(f) for f in study.files)}")
        return
    result = run_bench(chosen_methods, chosen_tasks, out, profile=profile, quick=quick, resume=resume,
                       registry=registry, progress=progress, pipelines_dir=pipelines, jobs=jobs,
                             executor=executor, executor_settings=parse_settings(executor_set))
    typer.echo((out / "results.md").read_text(encoding="utf-8"), nl=False)
    typer.echo(f"results: {', '.join(str(f) for f in result.files)}")
    if eval_world is not None:
        from caster_core.transfer_gap import transfer_gap

        gap = transfer_gap(out, eval_world, registry, methods=chosen_methods)
        typer.echo(gap.markdown(), nl=False)
        typer.echo(f"transfer: {', '.join(str(f) for f in gap.files)}")
