"""Finding a task: by name in the installed task suites, or from a task YAML file.

In a task file, ``scene`` is either the scene inline or the path of a scene YAML file,
relative to the task file. Mesh and texture paths in a scene are relative to the file the
scene is written in; loading makes them absolute and runs the scene's physical checks
(:func:`caster_core.scene.check_scene`), so errors name the object and the field.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from caster_core.errors import BadInputError, SpecError, UnknownPluginError
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.scene import FieldError, check_scene, field_message, item_label, resolve_scene_paths
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.yamlio import format_location, load_yaml, validation_message

M = TypeVar("M", bound=BaseModel)

SCENE_HINT = "see docs/scenes.md, or run `caster pipeline schema --out DIR` for the scene format"
TASK_HINT = "run `caster pipeline schema` for the task format"


def _named_item(data: Any, loc: tuple[Any, ...]) -> tuple[str, str | None]:
    """('object' or 'camera', its name) for the list item of ``data`` that ``loc`` points into."""
    kind, name, node = "object", None, data
    for key in loc:
        if isinstance(node, dict) and key in ("objects", "cameras"):
            kind = "object" if key == "objects" else "camera"
        if isinstance(node, dict) and isinstance(key, str):
            node = node.get(key)
        elif isinstance(node, list | tuple) and isinstance(key, int) and 0 <= key < len(node):
            node = node[key]
            if isinstance(node, dict) and isinstance(node.get("name"), str):
                name = node["name"]
        else:
            break
    return kind, name


def _without_tags(data: Any, loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """``loc`` without the tags pydantic inserts for tagged unions (``shape.pan.radius`` ->
    ``shape.radius``)."""
    out, node = [], data
    for key in loc:
        if isinstance(node, dict) and isinstance(key, str) and key not in node and node.get("type") == key:
            continue
        out.append(key)
        if isinstance(node, dict) and isinstance(key, str):
            node = node.get(key)
        elif isinstance(node, list | tuple) and isinstance(key, int) and 0 <= key < len(node):
            node = node[key]
        else:
            node = None
    return tuple(out)


def validate_spec(model: type[M], data: Any, source: str, hint: str) -> M:
    """``model.model_validate(data)``; a failure is a :class:`SpecError` naming the dotted
    field path and, inside ``objects`` or ``cameras``, the item's name."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raw_loc = tuple(first["loc"])
        cause = (first.get("ctx") or {}).get("error")
        if isinstance(cause, FieldError):
            loc = _without_tags(data, raw_loc + cause.loc)
            kind, name = _named_item(data, loc)
            message = field_message(source, format_location(loc), cause.item or name, cause.reason, kind)
        else:
            loc = _without_tags(data, raw_loc)
            kind, name = _named_item(data, loc)
            message = validation_message(exc, source)
            where = f"{source}: {format_location(raw_loc)}: "
            message = message.replace(where, f"{source}: {format_location(loc)}{item_label(kind, name)}: ", 1)
        raise SpecError(message, hint) from exc


def load_scene_file(path: Path) -> SceneSpec:
    """A scene from its YAML file: validated, mesh and texture paths made absolute against the
    file's folder, and checked (:func:`caster_core.scene.check_scene`)."""
    scene = validate_spec(SceneSpec, load_yaml(path), str(path), SCENE_HINT)
    scene = resolve_scene_paths(scene, path.parent)
    check_scene(scene, source=str(path))
    return scene


def load_task_file(path: Path) -> TaskSpec:
    """A task from its YAML file; a string ``scene`` is loaded from that file (relative to the
    task file), an inline scene has its paths resolved against the task file's folder."""
    data = load_yaml(path)
    inline = True
    if isinstance(data, dict) and isinstance(data.get("scene"), str):
        data = dict(data)
        scene_path = Path(data["scene"])
        data["scene"] = load_scene_file(scene_path if scene_path.is_absolute() else path.parent / scene_path).model_dump()
        inline = False
    task = validate_spec(TaskSpec, data, str(path), TASK_HINT)
    if inline:
        scene = resolve_scene_paths(task.scene, path.parent)
        check_scene(scene, source=str(path), prefix="scene.")
        task = task.model_copy(update={"scene": scene})
    return task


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



def twin_task(task: TaskSpec, built: SceneSpec) -> TaskSpec:
    """``task`` with its scene replaced by ``built`` (from a TwinBuilder): the built table and
    objects, the task's robot (the picture's ``W`` is its base frame), the task's cameras then
    the built ones, and the task's particle groups poured into the built containers. Raises
    BadInputError naming the objects the task needs that the picture did not give."""
    missing = [name for name in task.scene.object_names() if name not in set(built.object_names())
               and name not in task.scene.all_particle_names()]
    if missing:
        raise BadInputError(
            f"the twin built from the picture has no {missing} (built: {sorted(built.object_names())})",
            "check the segmenter's masks (segmenter/masks.npz) and the task's descriptions of those objects",
        )
    scene = built.model_dump(mode="json")
    cameras = [c.model_dump(mode="json") for c in task.scene.cameras]
    scene.update(
        robot=task.scene.robot.model_dump(mode="json"),
        cameras=cameras + [c for c in scene["cameras"] if c["name"] not in {c["name"] for c in cameras}],
        particles=[g.model_dump(mode="json") for g in task.scene.particles],
    )
    data = task.model_dump(mode="json")
    data["scene"] = scene
    return validate_spec(TaskSpec, data, f"the twin of task '{task.name}'", SCENE_HINT)
