"""``caster pipeline``: run, validate and describe pipeline specs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from caster_core.cli.main import state
from caster_core.errors import BadInputError, MissingFileError
from caster_core.pipeline.rundir import json_dumps, write_text
from caster_core.pipeline.spec import load_pipeline
from caster_core.pipeline.stack import is_stack_spec, load_stack_pipeline, read_spec, run_stack_pipeline

app = typer.Typer(help="Run and validate pipeline specs.", no_args_is_help=True)

SPEC = typer.Argument(..., help="Pipeline spec (YAML).", show_default=False)
SET = typer.Option([], "--set", help="Override a field before validation: a.b=c (repeatable).")


@app.command("validate")
def validate(ctx: typer.Context, spec: Path = SPEC, overrides: list[str] = SET) -> None:
    """Check a spec against the installed plugins, and find its task, without running it."""
    from caster_core.tasks import resolve_task

    registry = state(ctx).registry
    data = read_spec(spec, overrides)
    if is_stack_spec(data):
        stack = load_stack_pipeline(data, registry, str(spec), spec.resolve().parent)
        typer.echo(f"ok: {stack.spec.name} (stack: {', '.join(f'{k}={p.name}' for k, (p, _) in stack.stages.items())})")
        return
    resolved = load_pipeline(spec, registry, overrides)
    resolve_task(resolved.spec.task, registry)
    if resolved.spec.observation is not None and not resolved.spec.observation.is_file():
        raise MissingFileError(f"observation: file not found: {resolved.spec.observation}")
    stages = ", ".join(f"{s.key}={s.spec.name}" for s in resolved.stages) or "no stages"
    typer.echo(f"ok: {resolved.spec.name} ({stages})")


@app.command("run")
def run(
    ctx: typer.Context,
    spec: Path = SPEC,
    overrides: list[str] = SET,
    out: Path | None = typer.Option(None, "--out", help="Run directory (default: runs/<pipeline name>)."),
    resume: bool = typer.Option(False, "--resume", help="Continue a run directory: redo only what did not finish."),
    rerun: Path | None = typer.Option(
        None, "--rerun", help="Also write a rerun recording (.rrd) of the finished run: twin rollouts, tracks, reference."),
) -> None:
    """Run a pipeline, writing every artifact to the run directory."""
    from caster_core.pipeline.progress import NoProgress, RichProgress
    from caster_core.pipeline.runner import default_run_dir, run_pipeline

    registry = state(ctx).registry
    data = read_spec(spec, overrides)
    if rerun is not None:  # before the long run
        from caster_core.rerun_recording import check_recording_path, require_rerun

        if is_stack_spec(data):
            raise BadInputError(f"--rerun: {spec} is a stack spec; recordings are made of transfer pipelines",
                                "drop --rerun for stack specs")
        check_recording_path(rerun)
        require_rerun()
    if is_stack_spec(data):
        stack = load_stack_pipeline(data, registry, str(spec), spec.resolve().parent)
        run_dir = out or Path("runs") / stack.spec.name
        summary = run_stack_pipeline(stack, registry, run_dir, resume=resume, echo=lambda line: typer.echo(line, err=True))
        typer.echo(f"run directory: {run_dir}")
        typer.echo(json.dumps({v: {k: s[k] for k in ("successes", "trials", "interval95", "partial")} for v, s in summary["variants"].items()}))
        return
    resolved = load_pipeline(spec, registry, overrides)
    progress = RichProgress() if sys.stderr.isatty() else NoProgress()
    result = run_pipeline(resolved, registry, out or default_run_dir(resolved), resume=resume, progress=progress)
    typer.echo(f"run directory: {result.run_dir}")
    if rerun is not None:
        from caster_core.rerun_recording import write_recording

        sim_plan = resolved.stage("simulator")
        new_simulator = (lambda: sim_plan.spec.create(sim_plan.config)) if sim_plan is not None else None
        entities = write_recording(result.run_dir, rerun, new_simulator)
        typer.echo(f"rerun recording: {rerun} ({len(entities)} entities)")
    typer.echo(json.dumps(result.summary))


@app.command("schema")
def schema(
    ctx: typer.Context,
    out: Path | None = typer.Option(None, "--out", help="Write pipeline, task and scene schemas here (default: print the pipeline schema)."),
) -> None:
    """JSON Schemas of the pipeline (with the installed plugins), task and scene formats."""
    from caster_core.schemas import generate_schemas

    schemas = generate_schemas(state(ctx).registry)
    if out is None:
        typer.echo(json_dumps(schemas["pipeline.schema.json"]), nl=False)
        return
    for name, content in schemas.items():
        write_text(out / name, json_dumps(content))
        typer.echo(f"wrote {out / name}")
