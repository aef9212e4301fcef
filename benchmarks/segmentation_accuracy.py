"""How well a Segmenter finds the tasks' objects: mean IoU against the twin's rendered
segmentation.

For every task of a suite, the front camera's picture is rendered in the MuJoCo twin and
segmented with the task's descriptions, under four conditions:

- ``as_rendered``: the task's scene as it is;
- ``recoloured``: every object (particles aside) in another plain colour from a palette, its
  description's colour words replaced by the new colour's (place and size words kept);
- ``dim_light``: every light at 45 % (scene lights and headlight, diffuse and ambient);
- ``warm_light``: the lights tinted warm (red 100 %, green 85 %, blue 60 %);
- ``sensor_noise``: :func:`caster_core.sensor_noise.degrade` with its defaults (depth noise,
  holes, edge dropout, pixel noise).

Particles (``water_*``) are not scored. Usage::

    MUJOCO_GL=egl python benchmarks/segmentation_accuracy.py [--segmenter colour_depth] [--config JSON]
        [--tasks a,b] [--pictures DIR]

The last line of stdout is one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np

from caster_core.plots import masks_picture, save_png
from caster_core.registry import Registry
from caster_core.sensor_noise import SensorNoise, degrade
from caster_core.specs import TaskSpec
from caster_core.types import Observation

CONDITIONS = ("as_rendered", "recoloured", "dim_light", "warm_light", "sensor_noise")
LIGHTS = {"dim_light": np.array([0.45, 0.45, 0.45]), "warm_light": np.array([1.0, 0.85, 0.6])}
PALETTE = {"red": (0.85, 0.15, 0.15), "green": (0.2, 0.7, 0.25), "blue": (0.15, 0.3, 0.85), "yellow": (0.95, 0.85, 0.2),
           "orange": (1.0, 0.55, 0.05), "purple": (0.5, 0.2, 0.65), "pink": (0.95, 0.6, 0.7), "white": (0.95, 0.95, 0.95),
           "black": (0.12, 0.12, 0.13), "cyan": (0.25, 0.75, 0.8)}
"""Plain colours of the ``recoloured`` condition, by the word its description then uses."""


def recoloured(task: TaskSpec, seed: int) -> TaskSpec:
    """The task with each non-particle object in a distinct palette colour and descriptions to match."""
    from caster_vision.segmentation.colours import COLOUR_WORDS, SHADES

    rng = np.random.default_rng(seed)
    particles = task.scene.all_particle_names()
    movable = [o for o in task.scene.objects if o.name not in particles]
    words = [list(PALETTE)[i] for i in rng.permutation(len(PALETTE))[: len(movable)]]
    colour_of = {o.name: w for o, w in zip(movable, words, strict=True)}
    objects = tuple(o.model_copy(update={"rgba": (*PALETTE[colour_of[o.name]], 1.0), "texture": None}) if o.name in colour_of else o
                    for o in task.scene.objects)
    drop = set(COLOUR_WORDS) | set(SHADES) | {"and", "striped"}
    descriptions = dict(task.descriptions)
    for name, text in task.object_descriptions().items():
        if name in colour_of:
            kept = [w for w in re.findall(r"[a-z]+", text.lower()) if w not in drop and w not in {"a", "an", "the"}]
            descriptions[name] = " ".join(["a", colour_of[name], *kept])
    scene = task.scene.model_copy(update={"objects": objects})
    return task.model_copy(update={"scene": scene, "descriptions": descriptions})


def render(registry: Registry, task: TaskSpec, condition: str) -> Observation:
    simulator = registry.create("simulator", "mujoco")
    simulator.load(task.scene)
    if condition in LIGHTS:
        model, factor = simulator.model, LIGHTS[condition]
        model.light_diffuse[:] = model.light_diffuse * factor
        model.light_ambient[:] = model.light_ambient * factor
        model.vis.headlight.diffuse[:] = np.asarray(model.vis.headlight.diffuse) * factor
        model.vis.headlight.ambient[:] = np.asarray(model.vis.headlight.ambient) * factor
    observation = simulator.render(task.scene.cameras[0].name)
    if condition == "sensor_noise":
        observation = degrade(observation, SensorNoise(), seed=0)
    return observation


def score(observation: Observation, masks: dict[str, np.ndarray], particles: frozenset[str]) -> dict[str, float]:
    """IoU per object against the render's segmentation."""
    assert observation.segmentation is not None
    ids = {name: index for index, name in observation.labels.items()}
    result = {}
    for name, mask in masks.items():
        if name in particles:
            continue
        truth = observation.segmentation == ids[name]
        union = int((truth | mask).sum())
        result[name] = float((truth & mask).sum() / union) if union else 1.0
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segmenter", default="colour_depth")
    parser.add_argument("--config", default="{}", help='the segmenter\'s config as JSON, e.g. \'{"owlv2_path": "models/owlv2"}\'')
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--tasks", default="", help="comma-separated task names (default: every task of the suite)")
    parser.add_argument("--pictures", type=Path, default=None, help="write each picture with its masks as PNG here")
    args = parser.parse_args()

    registry = Registry.discover()
    suite = registry.create("task_suite", args.suite)
    segmenter = registry.create("segmenter", args.segmenter, json.loads(args.config))
    names = [n for n in args.tasks.split(",") if n] or list(suite.names())
    table: dict[str, dict[str, dict[str, float]]] = {c: {} for c in CONDITIONS}
    seconds = []
    for name in names:
        task = suite.load(name)
        for condition in CONDITIONS:
            shown = recoloured(task, seed=0) if condition == "recoloured" else task
            observation = render(registry, shown, condition)
            started = time.perf_counter()
            masks = {k: np.asarray(v, bool) for k, v in segmenter.segment(observation, shown.object_descriptions()).items()}
            seconds.append(time.perf_counter() - started)
            table[condition][name] = score(observation, masks, task.scene.all_particle_names())
            if args.pictures is not None:
                save_png(args.pictures / f"{name}_{condition}.png", masks_picture(observation.rgb, masks))
        print(f"{name:24s} " + "  ".join(
            f"{c}: " + " ".join(f"{o}={v:.2f}" for o, v in table[c][name].items()) for c in CONDITIONS), flush=True)

    figures: dict[str, object] = {"segmenter": args.segmenter, "tasks": len(names)}
    print(f"\n{'task':24s} " + " ".join(f"{c:>13s}" for c in CONDITIONS))
    for name in names:
        print(f"{name:24s} " + " ".join(f"{np.mean(list(table[c][name].values())):13.2f}" for c in CONDITIONS))
    for condition in CONDITIONS:
        values = [v for per_task in table[condition].values() for v in per_task.values()]
        figures[f"mean_iou_{condition}"] = round(float(np.mean(values)), 3)
        figures[f"objects_below_0.5_{condition}"] = int(sum(v < 0.5 for v in values))
        figures["objects"] = len(values)
    print(f"{'mean over objects':24s} " + " ".join(f"{figures[f'mean_iou_{c}']:13.3f}" for c in CONDITIONS))
    figures["segment_s_median"] = round(float(np.median(seconds)), 3)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
