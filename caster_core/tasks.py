"""Finding a task: by name in the installed task suites, or from a task YAML file.

In a task file, ``scene`` is either the scene inline or the path of a scene YAML file,
relative to the task file.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from caster_core.errors import UnknownPluginError
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.yamlio import load_model, load_yaml, validate


def load_scene_file(path: Path) -> SceneSpec:
    """A scene from its YAML file."""
    return load_model(SceneSpec, path, "run `caster pipeline schema` for the scene format")


def load_task_file(path: Path) -> TaskSpec:
    """A task from its YAML file; a string ``scene`` is loaded from that file."""
    data = load_yaml(path)
    if isinstance(data, dict) and isinstance(data.get("scene"), str):
        data = dict(data)
        scene_path = Path(data["scene"])
        data["scene"] = load_scene_file(scene_path if scene_path.is_absolute() else path.parent / scene_path).model_dump()
    return validate(TaskSpec, data, str(path), "run `caster pipeline schema` for the task format")


def task_names(registry: Registry) -> dict[str, str]:
    """Every task name of the installed suites -> the suite that has it."""
    names: dict[str, str] = {}
    for suite_name in registry.names(Kind.TASK_SUITE):
        suite = registry.create(Kind.TASK_SUITE, suite_name)
        for name in suite.names():
            names.setdefault(name, suite_name)
    return names


def resolve_task(ref: str | Path, registry: Registry) -> TaskSpec:
    """The task ``ref`` names: a YAML path or a task name from an installed suite."""
    if isinstance(ref, Path) or str(ref).endswith((".yaml", ".yml")):
        return load_task_file(Path(ref))
    names = task_names(registry)
    if ref in names:
        return registry.create(Kind.TASK_SUITE, names[ref]).load(ref)
    close = difflib.get_close_matches(str(ref), list(names), n=1, cutoff=0.5)
    hint = (f"did you mean '{close[0]}'? " if close else "") + (
        f"installed tasks: {', '.join(sorted(names))}" if names else "no task suite is installed; give task: PATH.yaml"
    )
    raise UnknownPluginError(f"task: no task named '{ref}'", hint)

