"""The transfer ceiling: ideal videos of every paper task, turned into robot executions in the
protocol's evaluation worlds (docs/evaluation.md). What a method loses here is the transfer
machinery's fault, not the method's.

Per task of the ``paper`` suite, with the scripted generator's ``ideal`` profile (no video
error at all) and the shipped pipelines otherwise unchanged (``pipelines/*.yaml``):

- ``reference`` (r): the task's own scripted reference trajectory, executed unchanged: how
  sensitive the task itself is to the evaluation worlds;
- ``truth_retarget`` (a): each video's seed built from the generator's ground-truth object
  motion (the truth sidecar ``video_generator/seed_XXX.truth.npz``, read by this benchmark
  only, never by a pipeline), executed unchanged: perception bypassed;
- ``perception_retarget`` (b): ``pipelines/retarget.yaml``, the seeds from the shipped
  perception (validator, tracker and depth as the pipelines configure them);
- ``perception_mimic``, ``perception_caster`` (b): ``pipelines/mimic.yaml`` and
  ``caster.yaml``, CEM in the twin from those seeds.

The three pipeline methods run through :func:`caster_core.bench.run_bench` on the same videos,
with ``--retarget-runs`` (default 20: every video) and ``--cem-runs`` (default 3) runs of
``--executions`` (default 3) executions each; (r) and (a) use the worlds of ``--retarget-runs``
runs. Every execution is judged in the development worlds (pipeline seed 0, the ones the
pipelines use: ``evaluation_world_seed(0, run, execution)``) and again, the same trajectory, in a
second set never used while developing (``evaluation_world_seed(4099, run, execution)``).
Per task and variant: successes, the 95 % Wilson interval and the failures by stage
(:mod:`caster_core.failures`). Run one process per task (``--tasks``) and merge with
``--resume``: a pipeline run holds its 20 videos and their depth in memory (~8 GB), and a
process that ran several tasks grew past 9 GB.

Resumable: the bench runs resume, and each task's (r), (a) and world-set results are cached in
``<out>/<task>/<variant>.json``; ``--resume`` keeps them, ``--tasks`` selects. Writes
``<out>/ceiling.json`` and ``<out>/ceiling.md``; prints a table per task, then as its last line
one JSON object.

    MUJOCO_GL=egl .venv/bin/python benchmarks/transfer_ceiling.py [--tasks banana_in_pan,close_lid]
        [--out runs/ceiling] [--resume] [--retarget-runs 20] [--cem-runs 3] [--executions 3]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from caster_core.bench import run_bench
from caster_core.errors import CasterError
from caster_core.evaluation import EvaluationWorldSettings, perturb_scene
from caster_core.failures import CATEGORIES, classify_execution
from caster_core.kinematics import RobotKinematics
from caster_core.pipeline.rundir import read_json
from caster_core.pipeline.transfer import evaluation_world_seed, execute_in_world
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.seeding import seed_from_tracks
from caster_core.specs import TaskSpec
from caster_core.tasks import load_task_file
from caster_core.trajectoryfile import read_trajectory
from caster_core.truthfile import load_truth
from caster_core.types import ObjectTrack

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("retarget", "mimic", "caster")
VARIANTS = ("reference", "truth_retarget", "perception_retarget", "perception_mimic", "perception_caster")
DEV_SEED = 0
HOLDOUT_SEED = 4099
Z95 = 1.959963984540054


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / (1 + Z95**2 / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def tally(categories: Iterable[str]) -> dict[str, Any]:
    """Successes, executions, the Wilson interval and the failures by stage of a list of
    categories (``no_trajectory`` counts as a failure)."""
    items = list(categories)
    k = sum(c == "success" for c in items)
    low, high = wilson(k, len(items))
    failures = {c: items.count(c) for c in (*CATEGORIES[1:], "no_trajectory") if items.count(c)}
    return {"successes": k, "executions": len(items), "rate": k / len(items) if items else 0.0,
            "wilson_95": [round(low, 4), round(high, 4)], "failures": failures}


class Executor:
    """Executes joint targets in a task's evaluation worlds the way the pipelines do
    (:func:`~caster_core.pipeline.transfer.execute_in_world`: a fresh simulator per world, built
    from the pipelines' simulator block)."""

    def __init__(self, registry: Registry, simulator: dict[str, Any], settings: EvaluationWorldSettings) -> None:
        config = {k: v for k, v in simulator.items() if k != "plugin"}
        self.new_simulator = lambda: registry.create(Kind.SIMULATOR, simulator["plugin"], config)
        self.settings = settings

    def category(self, task: TaskSpec, q: np.ndarray, gripper: np.ndarray, fps: float, world_seed: int, run: int,
                 execution: int, ik_error_m: float = 0.0, ik_error_rad: float = 0.0) -> str:
        world = perturb_scene(task.scene, evaluation_world_seed(world_seed, run, execution), self.settings)
        rollout = execute_in_world(self.new_simulator, world, q[None], gripper[None], fps)
        return classify_execution(task, rollout, gripper, ik_error_m=ik_error_m, ik_error_rad=ik_error_rad)


def method_files(folder: Path, retarget_runs: int, cem_runs: int, executions: int) -> Path:
    """The shipped pipeline files with the benchmark's run counts, in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for method in METHODS:
        data = yaml.safe_load((ROOT / "pipelines" / f"{method}.yaml").read_text())
        data["num_videos"] = max(int(data.get("num_videos", 20)), retarget_runs)
        data["transfer"] = {**data.get("transfer", {}), "runs": retarget_runs if method == "retarget" else cem_runs,
                            "executions": executions}
        (folder / f"{method}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return folder


def cached(path: Path, resume: bool, compute: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    """``compute(*args)``, or with ``resume`` what an earlier call saved in ``path``."""
    if resume and path.is_file():
        return json.loads(path.read_text())
    result = compute(*args)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    return result


def reference_variant(task: TaskSpec, executor: Executor, runs: int, executions: int) -> dict[str, Any]:
    from caster_tasks.suite import PaperSuite

    q, gripper = PaperSuite().reference(task.name)
    out = {}
    for name, world_seed in (("dev", DEV_SEED), ("holdout", HOLDOUT_SEED)):
        out[name] = [executor.category(task, q, gripper, task.clock.fps, world_seed, r, e)
                     for r in range(runs) for e in range(executions)]
    return out


def truth_variant(task: TaskSpec, run_dir: Path, executor: Executor, runs: int, executions: int) -> dict[str, Any]:
    """(a): every video's truth sidecar -> a seed -> executed unchanged (run ``r`` = video ``r``)."""
    kinematics = RobotKinematics.load(task.scene.robot.name)
    out: dict[str, list[str]] = {"dev": [], "holdout": []}
    for r in range(runs):
        truth = load_truth(run_dir / "video_generator", f"seed_{r:03d}")
        T = truth.num_frames
        tracks = {name: ObjectTrack(truth.object_poses[:, m], np.ones(T, bool), np.ones(T))
                  for m, name in enumerate(truth.object_names)}
        try:
            seed = seed_from_tracks(tracks, task.scene, task.handled_objects, task.clock, kinematics)
        except CasterError:  # a seed that cannot be built is a run without a trajectory
            for name in out:
                out[name] += ["no_trajectory"] * executions
            continue
        q = np.clip(seed.plan.joint_targets[0], kinematics.lower, kinematics.upper)
        gripper = seed.plan.gripper_targets[0]
        for name, world_seed in (("dev", DEV_SEED), ("holdout", HOLDOUT_SEED)):
            out[name] += [executor.category(task, q, gripper, task.clock.fps, world_seed, r, e, seed.diagnostics.ik_error_m,
                                            seed.diagnostics.ik_error_rad) for e in range(executions)]
    return out


def method_variant(task: TaskSpec, run_dir: Path, executor: Executor, executions: int) -> dict[str, Any]:
    """(b): the pipeline's own executions (dev worlds, read back) and the same trajectories in
    the holdout worlds."""
    out: dict[str, list[str]] = {"dev": [], "holdout": []}
    spec = yaml.safe_load((run_dir / "spec.yaml").read_text())
    for r in range(int(spec["transfer"]["runs"])):
        path = run_dir / "optimizer" / f"run_{r:03d}.json"
        record = read_json(path) if path.is_file() else {"status": "failed"}
        if record.get("status") != "executed":
            for name in out:
                out[name] += ["no_trajectory"] * executions
            continue
        for x in record["executions"]:
            out["dev"].append(x["failure"])
            trajectory = read_trajectory(path.with_name(f"run_{r:03d}_exec_{x['execution']}"))
            out["holdout"].append(executor.category(task, trajectory.joint_positions, trajectory.gripper_commands,
                                                    trajectory.fps, HOLDOUT_SEED, r, int(x["execution"]),
                                                    x.get("ik_error_m", 0.0), x.get("ik_error_rad", 0.0)))
    return out


def markdown(results: dict[str, dict[str, Any]]) -> str:
    """Two tables: success per task and variant (development worlds, with the 95 % Wilson
    interval, then the holdout worlds' rate), and the failures by stage of every variant that
    has any (development worlds)."""
    lines = ["| task | " + " | ".join(VARIANTS) + " |", "|---" * (len(VARIANTS) + 1) + "|"]
    for task, by_variant in results.items():
        cells = []
        for v in VARIANTS:
            d = by_variant.get(v)
            if d is None:
                cells.append("")
                continue
            dev, hold = d["dev"], d["holdout"]
            low, high = dev["wilson_95"]
            cells.append(f"{dev['successes']}/{dev['executions']} [{100 * low:.0f}, {100 * high:.0f}] · "
                         f"{hold['successes']}/{hold['executions']}")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    lines += ["", "| task | variant | failures (development worlds) |", "|---|---|---|"]
    for task, by_variant in results.items():
        for v in VARIANTS:
            failures = by_variant.get(v, {}).get("dev", {}).get("failures")
            if failures:
                lines.append(f"| {task} | {v} | " + ", ".join(f"{c} {n}" for c, n in failures.items()) + " |")
    return "\n".join(lines) + "\n"


def headline(results: dict[str, dict[str, Any]], worlds: str) -> dict[str, Any]:
    def rates(variant: str) -> dict[str, float]:
        return {t: by[variant][worlds]["rate"] for t, by in results.items() if variant in by}

    out: dict[str, Any] = {}
    for variant in VARIANTS:
        r = rates(variant)
        if r:
            out[f"{variant}_eval_min"] = round(min(r.values()), 4)
            out[f"{variant}_eval_mean"] = round(float(np.mean(list(r.values()))), 4)
    worst = {t: min(by[v][worlds]["rate"] for v in VARIANTS if v in by) for t, by in results.items()}
    out["worst_task"] = min(worst, key=worst.get) if worst else None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="", help="comma-separated task names (default: the paper suite)")
    parser.add_argument("--out", type=Path, default=Path("runs/ceiling"))
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--retarget-runs", type=int, default=20)
    parser.add_argument("--cem-runs", type=int, default=3)
    parser.add_argument("--executions", type=int, default=3)
    parser.add_argument("--methods", default=",".join(METHODS), help="pipeline methods to run (default: all three)")
    args = parser.parse_args()
    registry = Registry.discover()
    from caster_tasks.suite import PaperSuite

    tasks = [t for t in args.tasks.split(",") if t] or list(PaperSuite().names())
    methods = tuple(m for m in args.methods.split(",") if m)
    if methods[0] != "retarget":
        parser.error("--methods must start with retarget (its run provides the videos and (a)'s truth sidecars)")
    if not args.resume and args.out.is_dir() and any(args.out.iterdir()):
        parser.error(f"{args.out} already holds results: pass --resume to continue them, or choose another --out")
    started = time.perf_counter()
    pipelines = method_files(args.out / "pipelines", args.retarget_runs, args.cem_runs, args.executions)
    retarget_spec = yaml.safe_load((pipelines / "retarget.yaml").read_text())
    settings = EvaluationWorldSettings.model_validate(retarget_spec.get("transfer", {}).get("evaluation_world", {}))
    executor = Executor(registry, retarget_spec["stages"]["simulator"], settings)
    results: dict[str, dict[str, Any]] = {}
    for task_name in tasks:
        t0 = time.perf_counter()
        bench_dir = args.out / "bench"
        run_bench(methods, [task_name], bench_dir, profile="ideal", resume=True, registry=registry, pipelines_dir=pipelines)
        task = load_task_file(bench_dir / task_name / "retarget" / "task.yaml")
        folder = args.out / task_name
        run_dir = bench_dir / task_name / "retarget"
        raw = {
            "reference": cached(folder / "reference.json", args.resume, reference_variant, task, executor,
                                args.retarget_runs, args.executions),
            "truth_retarget": cached(folder / "truth_retarget.json", args.resume, truth_variant, task, run_dir, executor,
                                     args.retarget_runs, args.executions),
        }
        for method in methods:
            raw[f"perception_{method}"] = cached(folder / f"perception_{method}.json", args.resume, method_variant, task,
                                                 bench_dir / task_name / method, executor, args.executions)
        results[task_name] = {v: {w: tally(raw[v][w]) for w in ("dev", "holdout")} for v in raw}
        print(f"\n{task_name} ({time.perf_counter() - t0:.0f} s)", flush=True)
        for v, by in results[task_name].items():
            dev, hold = by["dev"], by["holdout"]
            print(f"  {v:22s} dev {dev['successes']:3d}/{dev['executions']:3d} [{dev['wilson_95'][0]:.2f}, "
                  f"{dev['wilson_95'][1]:.2f}]  holdout {hold['successes']:3d}/{hold['executions']:3d}  "
                  f"failures {dev['failures'] or '-'}", flush=True)
    summary = {**headline(results, "dev"), "holdout": headline(results, "holdout"),
               "worlds": {"dev": f"evaluation_world_seed({DEV_SEED}, run, execution)",
                          "holdout": f"evaluation_world_seed({HOLDOUT_SEED}, run, execution)"},
               "runs": {"retarget": args.retarget_runs, "cem": args.cem_runs, "executions": args.executions},
               "tasks": list(results), "duration_s": round(time.perf_counter() - started, 1),
               "machine": {"processor": platform.processor() or platform.machine(), "python": platform.python_version()}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ceiling.json").write_text(json.dumps({"summary": summary, "tasks": results}, indent=1))
    (args.out / "ceiling.md").write_text(markdown(results))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
