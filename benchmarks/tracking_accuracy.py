"""How well ``rigid_flow`` recovers the target's motion in scripted videos of the paper tasks.

For every task of the ``paper`` suite and each seed: the observation is rendered by the
``mujoco`` simulator from the task's first camera at 640x480; the ``scripted`` generator
(profile ``typical``, depth ``monocular``: unknown scale and shift plus 2 % per-pixel noise,
hand occluder drawn) renders a 121-frame video at 24 fps from the same camera with its ground
truth; ``rigid_flow`` (default config) tracks the task's first target, and its poses are
compared with the truth as shown in the frames. Frames/s is the tracker's own time (frames /
``track`` wall time, one process; set ``OMP_NUM_THREADS``/``taskset`` to pin cores).

Prints a per-task table, then as its LAST line one JSON object: ``median_position_error_m``
and ``median_rotation_error_deg`` (medians over all tracked frames of all videos),
``frames_per_s`` (total frames / total tracking time), per-task figures and the settings.

    .venv/bin/python benchmarks/tracking_accuracy.py [--seeds 1] [--frames 121]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from caster_core.registry import Registry
from caster_core.tasks import resolve_task, task_names
from caster_vision.evaluation import scripted_case, track_errors
from caster_vision.tracking.rigid_flow import RigidFlowTracker


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1, help="Videos per task (seeds 0..N-1).")
    parser.add_argument("--frames", type=int, default=121, help="Frames per video (24 fps).")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args()
    registry = Registry.discover()
    tasks = sorted(name for name, suite in task_names(registry).items() if suite == "paper")
    tracker = RigidFlowTracker()
    config = {"profile": "typical", "depth": "monocular"}
    rows, all_position, all_rotation = [], [], []
    total_frames, total_time = 0, 0.0
    print(f"{'task':24s} {'target':12s} {'seed':>4s} {'pos med m':>10s} {'rot med deg':>12s} {'visible':>8s} {'frames/s':>9s}")
    for name in tasks:
        task = resolve_task(name, registry)
        for seed in range(args.seeds):
            case = scripted_case(task, seed, args.width, args.height, args.frames, generator_config=config, registry=registry)
            target = case.task.targets[0]
            started = time.perf_counter()
            track = tracker.track(case.video, case.observation, case.task)[target]
            elapsed = time.perf_counter() - started
            position, rotation = track_errors(track, case.truth, target)
            total_frames += case.video.num_frames
            total_time += elapsed
            all_position.append(position)
            all_rotation.append(np.degrees(rotation))
            row = {
                "task": name, "target": target, "seed": seed,
                "median_position_error_m": float(np.median(position)),
                "median_rotation_error_deg": float(np.degrees(np.median(rotation))),
                "visible_fraction": float(track.visibility.mean()),
                "frames_per_s": case.video.num_frames / elapsed,
            }
            rows.append(row)
            print(f"{name:24s} {target:12s} {seed:4d} {row['median_position_error_m']:10.4f} "
                  f"{row['median_rotation_error_deg']:12.2f} {row['visible_fraction']:8.2f} {row['frames_per_s']:9.1f}", flush=True)
    summary = {
        "median_position_error_m": float(np.median(np.concatenate(all_position))),
        "median_rotation_error_deg": float(np.median(np.concatenate(all_rotation))),
        "frames_per_s": total_frames / total_time,
        "tasks": rows,
        "settings": {"seeds": args.seeds, "frames": args.frames, "size": [args.width, args.height], "generator": config,
                     "cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version()},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
