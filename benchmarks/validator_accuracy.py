"""Does the ``predicate`` validator keep correct-goal scripted videos and reject wrong-goal ones?

For every task of the ``paper`` suite: the observation is rendered by the ``mujoco`` simulator
from the task's first camera at 640x480 (with its segmentation: the first-frame masks); the
``scripted`` generator (profile ``typical``, depth ``monocular``) renders one video per seed
``0..N-1`` on the task's own clock with its ground truth; ``predicate`` (default config, tracker
``rigid_flow``) judges each. A video is *positive* when its truth says it is not a wrong-goal
video. Precision = kept positives / kept; recall = kept positives / positives.

Two references separate the tracker's errors from the replay rule's: ``oracle`` applies the
same replay (tracked objects only, pouring rule included) to the true poses of the objects the
tracker follows; ``truth`` judges the true poses of every object (particles included).

Prints a per-task table, then as its LAST line one JSON object: ``precision``, ``recall``,
``videos``, ``positives``, the same for ``oracle`` and ``truth``, per-task counts, timings.

    .venv/bin/python benchmarks/validator_accuracy.py [--seeds 20] [--tasks a,b] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.tasks import resolve_task, task_names
from caster_core.types import ObjectTrack

WIDTH, HEIGHT = 640, 480
GENERATOR = {"profile": "typical", "depth": "monocular"}


def _sized(task: Any) -> Any:
    cameras = [c.model_copy(update={"width": WIDTH, "height": HEIGHT}) for c in task.scene.cameras]
    return task.model_copy(update={"scene": task.scene.model_copy(update={"cameras": tuple(cameras)})})


def run_task(name: str, seeds: int) -> dict[str, Any]:
    registry = Registry.discover()
    task = _sized(resolve_task(name, registry))
    twin = registry.create(Kind.SIMULATOR, "mujoco")
    twin.load(task.scene)
    observation = twin.render(task.scene.cameras[0].name)
    generator = registry.create(Kind.VIDEO_GENERATOR, "scripted", GENERATOR)
    validator = registry.create(Kind.VALIDATOR, "predicate")
    config = validator.config
    clock = task.clock
    rows = []
    seconds = {"generate": 0.0, "validate": 0.0}
    for seed in range(seeds):
        started = time.perf_counter()
        video, truth = generator.generate_with_truth(task, observation, seed, clock.num_frames, clock.fps)
        seconds["generate"] += time.perf_counter() - started
        started = time.perf_counter()
        verdict = validator.validate(video, task, observation)
        seconds["validate"] += time.perf_counter() - started
        T = truth.num_frames
        true_tracks = {  # the objects rigid_flow follows by default: the targets
            n: ObjectTrack(poses_W=truth.object_poses[:, truth.object_names.index(n)], visibility=np.ones(T, bool),
                           confidence=np.ones(T))
            for n in task.targets
        }
        oracle = validator.judge(true_tracks, task, T, video.fps)
        names = task.scene.object_names()
        order = [truth.object_names.index(n) for n in names]
        rows.append({
            "seed": seed, "positive": not truth.wrong_goal, "kept": verdict.passed, "score": verdict.score,
            "oracle": oracle.passed,
            "truth": validator.score_motion(task, names, truth.object_poses[:, order], video.fps)[0] >= config.threshold,
            "reason": verdict.reasons[1] if not verdict.passed and len(verdict.reasons) > 1 else "",
        })
    return {"task": name, "rows": rows, "seconds": seconds}


def _rates(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    kept = [r for r in rows if r[key]]
    positives = [r for r in rows if r["positive"]]
    true_kept = sum(1 for r in kept if r["positive"])
    return {
        "precision": true_kept / len(kept) if kept else float("nan"),
        "recall": true_kept / len(positives) if positives else float("nan"),
        "kept": len(kept), "false_kept": len(kept) - true_kept, "missed": len(positives) - true_kept,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="Videos per task (seeds 0..N-1).")
    parser.add_argument("--tasks", default="", help="Comma-separated task names (default: the whole paper suite).")
    parser.add_argument("--workers", type=int, default=2, help="Tasks judged in parallel (processes).")
    args = parser.parse_args()
    registry = Registry.discover()
    tasks = [t for t in args.tasks.split(",") if t] or sorted(n for n, s in task_names(registry).items() if s == "paper")
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(run_task, tasks, [args.seeds] * len(tasks)))
    wall = time.perf_counter() - started
    print(f"{'task':24s} {'videos':>6s} {'pos':>4s} {'kept':>5s} {'false kept':>10s} {'missed':>7s} "
          f"{'oracle missed/false':>20s} {'truth missed/false':>19s}")
    everything = []
    per_task = {}
    for result in results:
        rows = result["rows"]
        everything += rows
        mine, oracle, truth = _rates(rows, "kept"), _rates(rows, "oracle"), _rates(rows, "truth")
        per_task[result["task"]] = {"predicate": mine, "oracle": oracle, "truth": truth, "seconds": result["seconds"],
                                    "misjudged": [{"seed": r["seed"], "positive": r["positive"], "score": r["score"],
                                                   "reason": r["reason"]} for r in rows if r["kept"] != r["positive"]]}
        positives = sum(r["positive"] for r in rows)
        print(f"{result['task']:24s} {len(rows):6d} {positives:4d} {mine['kept']:5d} {mine['false_kept']:10d} "
              f"{mine['missed']:7d} {oracle['missed']:>11d}/{oracle['false_kept']:<8d} {truth['missed']:>10d}/{truth['false_kept']:<8d}",
              flush=True)
    summary = {
        **{k: v for k, v in _rates(everything, "kept").items()},
        "videos": len(everything), "positives": sum(r["positive"] for r in everything),
        "oracle": _rates(everything, "oracle"), "truth": _rates(everything, "truth"),
        "tasks": per_task, "wall_s": wall,
        "settings": {"seeds": args.seeds, "size": [WIDTH, HEIGHT], "generator": GENERATOR, "workers": args.workers,
                     "cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version()},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
