"""How well ``rigid_flow`` recovers the target's motion in scripted videos of the paper tasks.

For every task of the ``paper`` suite and each seed (default five: seeds 0-4): the observation
is rendered by the ``mujoco`` simulator from the task's first camera at 640x480; the
``scripted`` generator (profile ``typical``, depth ``monocular``: unknown scale and shift plus
2 % per-pixel noise, hand occluder drawn) renders a 121-frame video at 24 fps from the same
camera with its ground truth; ``rigid_flow`` (default config) tracks the task's first target,
and its poses are compared with the truth as shown in the frames.

Rendering runs in ``--jobs`` worker processes, one task's seeds at a time; tracking runs in
this process only while no worker renders, so frames/s is the tracker's own time (frames /
``track`` wall time; set ``OMP_NUM_THREADS``/``taskset`` to pin cores).

Prints a per-task table, then as its LAST line one JSON object: ``median_position_error_m``
and ``median_rotation_error_deg`` (medians over all tracked frames of all videos, every task
and seed pooled), ``frames_per_s`` (total frames / total tracking time), per-video and per-task
figures and the settings.

    .venv/bin/python benchmarks/tracking_accuracy.py [--seeds 5] [--frames 121] [--jobs 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from caster_core.registry import Registry
from caster_core.tasks import resolve_task, task_names
from caster_core.types import GroundTruth, Observation, Video
from caster_vision.evaluation import scripted_case, sized_task, track_errors
from caster_vision.specs import RigidFlowConfig
from caster_vision.tracking.rigid_flow import RigidFlowTracker

GENERATOR = {"profile": "typical", "depth": "monocular"}


def _plain(value: Any) -> Any:
    """Mappings (read-only views included) as dicts, recursively, so a case can be pickled."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _render(name: str, seed: int, width: int, height: int, frames: int) -> dict[str, dict[str, Any]]:
    """Worker: the observation, video and truth of one scripted case, as plain fields."""
    case = scripted_case(name, seed, width, height, frames, generator_config=GENERATOR)
    return {part: {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
            for part, obj in (("observation", case.observation), ("video", case.video), ("truth", case.truth))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="Videos per task (seeds 0..N-1); default 5.")
    parser.add_argument("--frames", type=int, default=121, help="Frames per video (24 fps).")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--jobs", type=int, default=2, help="Worker processes that render the videos (tracking is not parallel).")
    parser.add_argument("--config", default="{}", help='Tracker settings as JSON over the defaults, e.g. \'{"model_search": false}\'.')
    args = parser.parse_args()
    registry = Registry.discover()
    tasks = sorted(name for name, suite in task_names(registry).items() if suite == "paper")
    tracker = RigidFlowTracker(RigidFlowConfig.model_validate(json.loads(args.config)))
    rows, all_position, all_rotation = [], [], []
    per_task: dict[str, tuple[list[np.ndarray], list[np.ndarray], list[float]]] = {}
    total_frames, total_time = 0, 0.0
    started_all = time.perf_counter()
    print(f"{'task':24s} {'target':12s} {'seed':>4s} {'pos med m':>10s} {'rot med deg':>12s} {'visible':>8s} {'frames/s':>9s}")
    with multiprocessing.get_context("spawn").Pool(max(1, args.jobs)) as pool:
        for name in tasks:
            task = sized_task(resolve_task(name, registry), args.width, args.height)
            jobs = [(name, seed, args.width, args.height, args.frames) for seed in range(args.seeds)]
            cases = pool.starmap(_render, jobs)  # all seeds of this task rendered before tracking starts
            for seed, parts in enumerate(cases):
                observation, video, truth = Observation(**parts["observation"]), Video(**parts["video"]), GroundTruth(**parts["truth"])
                target = task.targets[0]
                started = time.perf_counter()
                track = tracker.track(video, observation, task)[target]
                elapsed = time.perf_counter() - started
                position, rotation = track_errors(track, truth, target)
                rotation = np.degrees(rotation)
                total_frames += video.num_frames
                total_time += elapsed
                all_position.append(position)
                all_rotation.append(rotation)
                pooled = per_task.setdefault(name, ([], [], []))
                pooled[0].append(position)
                pooled[1].append(rotation)
                pooled[2].append(float(track.visibility.mean()))
                row = {
                    "task": name, "target": target, "seed": seed,
                    "median_position_error_m": float(np.median(position)),
                    "median_rotation_error_deg": float(np.median(rotation)),
                    "visible_fraction": float(track.visibility.mean()),
                    "frames_per_s": video.num_frames / elapsed,
                }
                rows.append(row)
                print(f"{name:24s} {target:12s} {seed:4d} {row['median_position_error_m']:10.4f} "
                      f"{row['median_rotation_error_deg']:12.2f} {row['visible_fraction']:8.2f} {row['frames_per_s']:9.1f}", flush=True)
    tasks_summary = {
        name: {"median_position_error_m": float(np.median(np.concatenate(p))), "median_rotation_error_deg": float(np.median(np.concatenate(r))),
               "visible_fraction": float(np.mean(v))}
        for name, (p, r, v) in per_task.items()
    }
    print(f"per task, all frames of all {args.seeds} seeds pooled:")
    for name, s in tasks_summary.items():
        print(f"{name:24s} {s['median_position_error_m']:10.4f} {s['median_rotation_error_deg']:12.2f} {s['visible_fraction']:8.2f}")
    summary = {
        "median_position_error_m": float(np.median(np.concatenate(all_position))),
        "median_rotation_error_deg": float(np.median(np.concatenate(all_rotation))),
        "frames_per_s": total_frames / total_time,
        "per_task": tasks_summary,
        "tasks": rows,
        "settings": {"seeds": args.seeds, "frames": args.frames, "size": [args.width, args.height], "generator": GENERATOR,
                     "jobs": args.jobs, "wall_s": round(time.perf_counter() - started_all, 1),
                     "cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version()},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
