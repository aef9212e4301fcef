"""``caster scene build``: a twin scene from one RGB-D picture.

The picture (``observation.npz``, docs/observation-format.md) is segmented by a Segmenter
plugin with the objects' descriptions, and a TwinBuilder plugin builds the scene from it and
the masks. Written next to ``--out``: the scene YAML, the masks (``<stem>.masks.npz``) and a
picture of them (``<stem>.masks.png``) to check by eye.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from caster_core.cli.main import state
from caster_core.errors import BadInputError
from caster_core.plugin import Kind

app = typer.Typer(help="Build a twin scene from an RGB-D picture.", no_args_is_help=True)


def _objects(pairs: list[str], task_ref: str | None, registry: object) -> dict[str, str]:
    """Object name -> description from ``--object NAME=WORDS`` and the task's descriptions."""
    objects: dict[str, str] = {}
    if task_ref is not None:
        from caster_core.tasks import resolve_task

        task = resolve_task(Path(task_ref) if task_ref.endswith((".yaml", ".yml")) else task_ref, registry)  # type: ignore[arg-type]
        particles = task.scene.all_particle_names()
        objects.update({k: v for k, v in task.object_descriptions().items() if k not in particles})
    for pair in pairs:
        name, sep, words = pair.partition("=")
        if not sep or not name.strip():
            raise BadInputError(f"--object {pair!r}: expected NAME=DESCRIPTION", 'for example --object banana="a yellow banana"')
        objects[name.strip()] = words.strip() or name.strip().replace("_", " ")
    if not objects:
        raise BadInputError("no objects to find", 'name them with --object NAME="what it looks like" (repeatable) or --task TASK')
    return objects


@app.command("build")
def build(
    ctx: typer.Context,
    observation_path: Path = typer.Argument(..., help="The picture: observation.npz (docs/observation-format.md)."),
    out: Path = typer.Option(..., "--out", help="The scene YAML to write (masks and their picture go next to it)."),
    objects: list[str] = typer.Option([], "--object", help='NAME="what it looks like", one per object (repeatable).'),
    task_ref: str | None = typer.Option(None, "--task", help="Take the objects and descriptions from this task (name or file)."),
    segmenter_name: str = typer.Option("colour_depth", "--segmenter", help="Segmenter plugin."),
    builder_name: str = typer.Option("primitives", "--twin-builder", help="TwinBuilder plugin."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out."),
) -> None:
    """Segment the picture, build the scene, write it; print each object's shape and pose."""
    import yaml

    from caster_core.pipeline.artifacts import load_observation
    from caster_core.pipeline.rundir import write_npz, write_text
    from caster_core.plots import masks_picture, save_png
    from caster_core.specs import SceneSpec

    registry = state(ctx).registry
    if out.exists() and not force:
        raise BadInputError(f"{out} exists", "pass --force to overwrite it, or choose another --out")
    if not observation_path.is_file():
        raise BadInputError(f"no observation file {observation_path}", "see docs/observation-format.md for what it holds")
    observation = load_observation(observation_path)
    wanted = _objects(objects, task_ref, registry)
    segmenter = registry.create(Kind.SEGMENTER, segmenter_name)
    builder = registry.create(Kind.TWIN_BUILDER, builder_name)
    masks = {name: np.asarray(mask, bool) for name, mask in segmenter.segment(observation, wanted).items()}
    stem = out.with_suffix("")
    pictured = stem.with_name(stem.name + ".masks.png")
    write_npz(stem.with_name(stem.name + ".masks.npz"), **masks)
    save_png(pictured, masks_picture(observation.rgb, masks))
    missing = [name for name in wanted if name not in masks or not masks[name].any()]
    if missing:
        raise BadInputError(f"segmenter '{segmenter_name}' found no {missing} in the picture (no scene written)",
                            f"look at {pictured}; describe those objects by colour, place or size words")
    scene = builder.build(observation, masks)
    if not isinstance(scene, SceneSpec):
        raise BadInputError(f"twin builder '{builder_name}' returned a {type(scene).__name__}, not a SceneSpec")
    write_text(out, yaml.safe_dump(scene.model_dump(mode="json"), sort_keys=False, width=120))
    for obj in scene.objects:
        typer.echo(f"{obj.name:16s} {obj.shape.type:9s} {_dimensions(obj.shape.model_dump(mode='json'))}  "
                   f"at [{', '.join(f'{v:.3f}' for v in obj.pose[:3])}] m")
    typer.echo(f"table at {scene.table.height:.3f} m, {scene.table.size[0]:.2f} x {scene.table.size[1]:.2f} m; "
               f"wrote {out} and {pictured}")


def _dimensions(shape: dict[str, object]) -> str:
    """``radius=0.018 length=0.130``: a shape's numbers in mm-rounded metres."""
    def shown(value: object) -> str:
        if isinstance(value, float):
            return f"{value:.3f}"
        if isinstance(value, list):
            return "[" + ", ".join(shown(v) for v in value) + "]"
        return str(value)

    return " ".join(f"{k}={shown(v)}" for k, v in shape.items() if k != "type" and v is not None)
