"""How well a TwinBuilder recovers the tasks' objects from one RGB-D picture.

For every task of a suite, the front camera's picture is rendered in the MuJoCo twin, the
masks are taken from the render's segmentation (or, with ``--segmenter NAME``, from that
segmenter with the task's descriptions, on each picture), and the twin builder builds a scene from the
picture and the masks, once from the clean picture and once from
``degrade(picture, SensorNoise(), seed=0)`` (depth noise, holes, edge dropout, pixel noise;
``--noise-seed`` picks another seed).
Each built object is compared with the task's true object at the pose the picture shows
(hinged parts at their initial hinge angle):

- ``type``: whether the built shape type is the true one;
- ``origin_cm``: distance between the built and true object origins (cm);
- ``bbox_cm``: distance between the centres of their axis-aligned bounding boxes in ``W`` (cm);
- ``size_pct``: mean relative error of those boxes' x, y, z extents (%);
- ``iou``: 3-D IoU of the two bounding boxes;
- ``yaw_deg``: yaw error modulo the true shape's symmetry (90 deg for a square box, 180 deg
  for an oblong box or a lying capsule, 360 deg for a pan); none for shapes round about z,
  or where the built shape has no yaw to compare.

Particles (``water_*``) are not built or scored. Hinged parts (``close_lid``'s lid,
``cover_bucket``'s knob) are built as free objects. Usage::

    MUJOCO_GL=egl python benchmarks/twin_accuracy.py [--builder primitives] [--suite paper] [--tasks a,b]
        [--camera front] [--noise-seed 0] [--segmenter colour_depth]

The last line of stdout is one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from caster_core.geometry import pose_to_matrix
from caster_core.registry import Registry
from caster_core.scene import ObjectSpec, initial_poses
from caster_core.sensor_noise import SensorNoise, degrade
from caster_core.shapes import object_aabb

ROUND_ABOUT_Z = ("cylinder", "sphere", "bucket", "bowl")


def yaw_of(obj: ObjectSpec, X_WO: np.ndarray) -> tuple[float, float] | None:
    """(yaw, symmetry period) of an object's horizontal orientation, both rad; None where it
    has none (round about z, or not upright)."""
    R = X_WO[:3, :3]
    kind = obj.shape.type
    if kind in ("capsule", "cylinder") and abs(R[2, 2]) < 0.5:  # lying: the axis
        return math.atan2(R[1, 2], R[0, 2]), math.pi
    if kind in ROUND_ABOUT_Z or kind == "mesh" or abs(R[2, 2]) < 0.9:
        return None
    yaw = math.atan2(R[1, 0], R[0, 0])
    if kind == "pan":
        return (yaw, 2 * math.pi) if obj.shape.handle_length > 0 else None
    lo, hi = object_aabb(obj, np.eye(4))
    ex, ey = (hi - lo)[:2]
    if abs(ex - ey) < 0.1 * max(ex, ey):
        return (None if kind == "ellipsoid" else (yaw, 0.5 * math.pi))
    return (yaw if ex >= ey else yaw + 0.5 * math.pi), math.pi


def compare(built: ObjectSpec, true: ObjectSpec, X_WO_true: np.ndarray) -> dict[str, float | str | None]:
    X_WO_built = pose_to_matrix(np.asarray(built.pose, float))
    lo_b, hi_b = object_aabb(built)
    lo_t, hi_t = object_aabb(true, X_WO_true)
    inter = np.prod(np.clip(np.minimum(hi_b, hi_t) - np.maximum(lo_b, lo_t), 0.0, None))
    union = np.prod(hi_b - lo_b) + np.prod(hi_t - lo_t) - inter
    yaw_t, yaw_b = yaw_of(true, X_WO_true), yaw_of(built, X_WO_built)
    yaw_err = None
    if yaw_t is not None and yaw_b is not None:
        period = yaw_t[1]
        d = (yaw_b[0] - yaw_t[0] + 0.5 * period) % period - 0.5 * period
        yaw_err = abs(math.degrees(d))
    return {
        "true_type": true.shape.type, "built_type": built.shape.type,
        "origin_cm": 100 * float(np.linalg.norm(X_WO_built[:3, 3] - X_WO_true[:3, 3])),
        "bbox_cm": 100 * float(np.linalg.norm(0.5 * (lo_b + hi_b) - 0.5 * (lo_t + hi_t))),
        "size_pct": 100 * float(np.mean(np.abs((hi_b - lo_b) - (hi_t - lo_t)) / (hi_t - lo_t))),
        "iou": float(inter / union),
        "yaw_deg": yaw_err,
    }


def summary(rows: list[dict]) -> dict[str, float]:
    def mean(key: str) -> float:
        values = [r[key] for r in rows if r[key] is not None]
        return round(float(np.mean(values)), 3) if values else float("nan")

    def median(key: str) -> float:
        values = [r[key] for r in rows if r[key] is not None]
        return round(float(np.median(values)), 3) if values else float("nan")

    return {
        "objects": len(rows),
        "type_accuracy": round(float(np.mean([r["true_type"] == r["built_type"] for r in rows])), 3),
        "origin_cm_mean": mean("origin_cm"), "origin_cm_median": median("origin_cm"),
        "bbox_cm_mean": mean("bbox_cm"), "bbox_cm_median": median("bbox_cm"),
        "size_pct_mean": mean("size_pct"), "size_pct_median": median("size_pct"),
        "iou_mean": mean("iou"),
        "yaw_deg_mean": mean("yaw_deg"), "yaw_deg_max": round(max([r["yaw_deg"] for r in rows if r["yaw_deg"] is not None], default=float("nan")), 3),
        "yaw_objects": sum(r["yaw_deg"] is not None for r in rows),
    }


def machine() -> str:
    """The CPU model and count, and the Python version."""
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")]
        model = names[0] if names else model
    return f"{model}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--builder", default="primitives")
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--tasks", default="", help="comma-separated task names (default: all of the suite)")
    parser.add_argument("--camera", default="front")
    parser.add_argument("--noise-seed", type=int, default=0, help="seed of degrade() for the noisy picture")
    parser.add_argument("--segmenter", default=None,
                        help="masks from this segmenter with the task's descriptions, per picture (default: the render's exact masks)")
    args = parser.parse_args()

    registry = Registry.discover()
    suite = registry.create("task_suite", args.suite)
    names = [n for n in args.tasks.split(",") if n] or list(suite.names())
    builder = registry.create("twin_builder", args.builder)
    segmenter = registry.create("segmenter", args.segmenter) if args.segmenter else None
    sim = registry.create("simulator", "mujoco")
    rows: dict[str, list[dict]] = {"clean": [], "noisy": []}
    seconds: list[float] = []
    unseen: list[str] = []
    header = f"{'task':<22} {'object':<13} {'true':<9} | {'clean: built':<12} {'orig':>5} {'bbox':>5} {'size%':>6} {'iou':>5} {'yaw':>5} | {'noisy: built':<12} {'orig':>5} {'bbox':>5} {'size%':>6} {'iou':>5} {'yaw':>5}"
    print(header)
    print("-" * len(header))
    for name in names:
        task = suite.load(name)
        scene = task.scene
        particles = scene.all_particle_names()
        sim.load(scene)
        clean = sim.render(args.camera)
        assert clean.segmentation is not None
        masks = {label: clean.segmentation == index for index, label in clean.labels.items() if label not in particles}
        unseen += [f"{name}/{label}" for label, mask in masks.items() if not mask.any()]
        truth = initial_poses(scene)
        results = {}
        for condition, observation in (("clean", clean), ("noisy", degrade(clean, SensorNoise(), seed=args.noise_seed))):
            if segmenter is not None:
                found = segmenter.segment(observation, {k: v for k, v in task.object_descriptions().items() if k not in particles})
                masks = {label: np.asarray(mask, bool) for label, mask in found.items()}
            start = time.perf_counter()
            built = builder.build(observation, masks)
            seconds.append(time.perf_counter() - start)
            results[condition] = {o.name: compare(o, scene.object(o.name), truth[o.name]) for o in built.objects}
            rows[condition] += results[condition].values()
        for label in results["clean"]:
            c, n = results["clean"][label], results["noisy"].get(label)

            def cells(r: dict | None) -> str:
                if r is None:
                    return f"{'(not built)':<12} {'':>5} {'':>5} {'':>6} {'':>5} {'':>5}"
                yaw = "-" if r["yaw_deg"] is None else f"{r['yaw_deg']:.1f}"
                return f"{r['built_type']:<12} {r['origin_cm']:5.1f} {r['bbox_cm']:5.1f} {r['size_pct']:6.1f} {r['iou']:5.2f} {yaw:>5}"

            hinged = " (hinged)" if scene.object(label).attached is not None else ""
            print(f"{name:<22} {(label + hinged)[:13]:<13} {c['true_type']:<9} | {cells(c)} | {cells(n)}")
    print()
    figures = {
        "builder": args.builder, "segmenter": args.segmenter, "suite": args.suite, "tasks": len(names), "camera": args.camera,
        "clean": summary(rows["clean"]), "noisy": summary(rows["noisy"]),
        "seconds_per_build_mean": round(float(np.mean(seconds)), 3),
        "unseen_objects": unseen,
        "noise_seed": args.noise_seed,
        "machine": machine(),
    }
    for condition in ("clean", "noisy"):
        s = figures[condition]
        print(f"{condition}: type {s['type_accuracy']:.0%}, origin {s['origin_cm_mean']:.2f} cm (median {s['origin_cm_median']:.2f}), "
              f"bbox centre {s['bbox_cm_mean']:.2f} cm (median {s['bbox_cm_median']:.2f}), size {s['size_pct_mean']:.1f} % "
              f"(median {s['size_pct_median']:.1f}), bbox IoU {s['iou_mean']:.2f}, yaw {s['yaw_deg_mean']:.2f} deg "
              f"(max {s['yaw_deg_max']:.2f}, {s['yaw_objects']} objects)")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
