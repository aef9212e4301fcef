"""Checks for TaskSuites."""

from __future__ import annotations

from caster_core.errors import BadInputError
from caster_core.plugin import Kind
from caster_core.specs import TaskSpec
from caster_core.testing.contracts.base import CheckContext, contract, require


@contract(Kind.TASK_SUITE)
def names_load_tasks(ctx: CheckContext) -> None:
    """names() is a non-empty sorted tuple of unique strings; load(name) is that TaskSpec."""
    suite = ctx.build()
    names = suite.names()
    require(isinstance(names, tuple) and len(names) > 0, f"names() must be a non-empty tuple, got {names!r}")
    require(all(isinstance(n, str) and n for n in names), f"names() must be non-empty strings: {names!r}")
    require(list(names) == sorted(set(names)), f"names() must be sorted and unique: {names!r}")
    for name in names:
        task = suite.load(name)
        require(isinstance(task, TaskSpec), f"load({name!r}) returned a {type(task).__name__}, not a TaskSpec")
        require(task.name == name, f"load({name!r}) returned the task named {task.name!r}")


@contract(Kind.TASK_SUITE)
def tasks_are_stable(ctx: CheckContext) -> None:
    """Loading a task twice, or from a fresh instance, gives equal tasks that survive JSON."""
    first, second = ctx.build(), ctx.build()
    for name in first.names():
        task = first.load(name)
        require(task == first.load(name) and task == second.load(name), f"load({name!r}) is not the same task every time")
        again = TaskSpec.model_validate_json(task.model_dump_json())
        require(again == task, f"task {name!r} changed through JSON")


@contract(Kind.TASK_SUITE)
def unknown_name_is_a_clear_error(ctx: CheckContext) -> None:
    """load of an unknown name raises BadInputError (e.g. UnknownPluginError) naming a known task."""
    suite = ctx.build()
    names = suite.names()
    try:
        suite.load("no_such_task_anywhere")
    except BadInputError as exc:
        text = f"{exc} {exc.hint}"
        require(any(name in text for name in names), f"the error names none of the known tasks {list(names)}: {text}")
        return
    raise AssertionError("load('no_such_task_anywhere') returned a task")
