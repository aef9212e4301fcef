"""``caster tasks``: list, show and verify the tasks of every installed task suite.

``verify`` runs, for each task, the suite's scripted reference (capability ``reference``) and a
do-nothing trajectory (home held, gripper open) in a simulator built through the registry, and
judges both with the task's success predicate: the reference must succeed and doing nothing
must fail.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from caster_core.cli.main import state
from caster_core.errors import BadInputError, CasterError, UnknownPluginError
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.tasks import resolve_task, task_names

app = typer.Typer(help="List, show and verify the tasks of the installed task suites.", no_args_is_help=True)

def _task_names(registry: Registry) -> dict[str, str]:
    names = task_names(registry)
    if not names:
        raise UnknownPluginError("no task suite is installed", "pip install -e plugins/caster-tasks")
    return names


def _load(registry: Registry, names: dict[str, str], name: str) -> tuple[Any, TaskSpec]:
    if name not in names:
        import difflib

        close = difflib.get_close_matches(name, list(names), n=1, cutoff=0.5)
        hint = (f"did you mean '{close[0]}'? " if close else "") + f"installed tasks: {', '.join(sorted(names))}"
        raise UnknownPluginError(f"no task named '{name}'", hint)
    suite = registry.create(Kind.TASK_SUITE, names[name])
    return suite, suite.load(name)


def _success_data(task: TaskSpec) -> Any:
    success = task.success
    return success.model_dump(mode="json", exclude_none=True) if hasattr(success, "model_dump") else success


@app.command("list")
def list_tasks(ctx: typer.Context, as_json: bool = typer.Option(False, "--json", help="One JSON array on stdout.")) -> None:
    """List every task of the installed suites: name, suite, prompt and objects."""
    registry = state(ctx).registry
    names = _task_names(registry)
    rows = []
    for name in sorted(names):
        _, task = _load(registry, names, name)
        rows.append({"name": name, "suite": names[name], "prompt": task.prompt, "objects": list(task.scene.object_names())})
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table("name", "suite", "prompt", "objects", box=None)
    for row in rows:
        objects = row["objects"]
        shown = ", ".join(objects[:6]) + (f", ... ({len(objects)} in all)" if len(objects) > 6 else "")
        table.add_row(row["name"], row["suite"], escape(row["prompt"]), escape(shown))
    Console(width=None if sys.stdout.isatty() else 200).print(table)


@app.command("show")
def show(ctx: typer.Context, name: str = typer.Argument(..., help="Task name, or a task file (.yaml).")) -> None:
    """Print a task as YAML, then its roles, relations and success predicate."""
    import yaml

    registry = state(ctx).registry
    if name.endswith((".yaml", ".yml")):
        task = resolve_task(Path(name), registry)  # a missing or invalid file is a clear error
        typer.echo(f"# task '{task.name}' from file {name}")
    else:
        names = _task_names(registry)
        _, task = _load(registry, names, name)
        typer.echo(f"# task '{name}' from suite '{names[name]}'")
    typer.echo(yaml.safe_dump(task.model_dump(mode="json"), sort_keys=False, width=120).rstrip())
    summary = {
        "roles": {"targets": list(task.targets), "context": list(task.context), "irrelevant": list(task.irrelevant)},
        "relations": [r.model_dump(mode="json") for r in task.relations],
        "success": _success_data(task),
        "constraints": task.constraints.model_dump(mode="json"),
    }
    typer.echo("# summary")
    typer.echo(yaml.safe_dump(summary, sort_keys=False, width=120).rstrip())


def _verify_one(simulator: Any, suite: Any, task: TaskSpec) -> dict[str, Any]:
    """Reference and do-nothing rollouts of ``task``, judged by its success predicate."""
    from caster_core.kinematics import RobotKinematics
    from caster_core.predicates import evaluate_rollout

    start = time.perf_counter()
    q_ref, g_ref = suite.reference(task.name)
    q_ref, g_ref = np.asarray(q_ref, float), np.asarray(g_ref, float)
    kinematics = RobotKinematics.load(task.scene.robot.name)
    q_idle = np.repeat(kinematics.home[None], len(q_ref), axis=0)
    g_idle = np.zeros(len(q_ref))
    simulator.load(task.scene)
    # Two rows of one batch: rows never influence each other (the simulator contract).
    rollout = simulator.rollout(np.stack([q_ref, q_idle]), np.stack([g_ref, g_idle]), task.clock.fps)
    report = evaluate_rollout(task.success, task, rollout)
    passed = np.asarray(report.passed, bool)
    reasons = report.reasons
    return {
        "task": task.name,
        "reference_success": bool(passed[0]),
        "do_nothing_success": bool(passed[1]),
        "reasons": {"reference": reasons[0], "do_nothing": reasons[1]},
        "duration_s": round(time.perf_counter() - start, 2),
    }


@app.command("verify")
def verify(
    ctx: typer.Context,
    name: str | None = typer.Argument(None, help="Task name."),
    all_tasks: bool = typer.Option(False, "--all", help="Verify every installed task."),
    simulator_name: str = typer.Option("mujoco", "--simulator", help="Simulator plugin that runs the rollouts."),
) -> None:
    """Run each task's reference (must succeed) and a do-nothing trajectory (must fail) in the
    simulator; one JSON object per task on stdout; exit 1 when any check fails."""
    registry = state(ctx).registry
    if all_tasks == (name is not None):
        raise BadInputError("give a task NAME or --all (not both)", "for example: caster tasks verify banana_in_pan")
    names = _task_names(registry)
    chosen = sorted(names) if all_tasks else [name]
    for task_name in chosen:
        _load(registry, names, task_name)  # unknown names fail before any rollout
    simulator = registry.create(Kind.SIMULATOR, simulator_name)
    failed: list[str] = []
    try:
        for i, task_name in enumerate(chosen, start=1):
            typer.echo(f"[{i}/{len(chosen)}] {task_name} ...", err=True)
            suite, task = _load(registry, names, task_name)
            entry = registry.get(Kind.TASK_SUITE, names[task_name])
            if "reference" not in entry.capabilities or not callable(getattr(suite, "reference", None)):
                raise CasterError(f"task suite '{names[task_name]}' has no reference trajectories (capability 'reference')",
                                  "only suites that declare capability 'reference' can be verified")
            try:
                result = _verify_one(simulator, suite, task)
            except CasterError as exc:  # a reference that cannot be built is a failing reference
                result = {"task": task_name, "reference_success": False, "do_nothing_success": None,
                          "reasons": {"reference": [exc.message], "do_nothing": []}, "duration_s": None}
            ok = result["reference_success"] and result["do_nothing_success"] is False
            typer.echo(json.dumps(result))
            typer.echo(f"[{i}/{len(chosen)}] {task_name}: {'ok' if ok else 'FAILED'} ({result['duration_s']} s)", err=True)
            if not ok:
                failed.append(task_name)
    finally:
        close = getattr(simulator, "close", None)
        if callable(close):
            close()
    if failed:
        raise CasterError(f"{len(failed)} of {len(chosen)} task(s) failed verification: {', '.join(failed)}",
                          "a failing reference does not reach the task's success predicate; see its reasons above")
