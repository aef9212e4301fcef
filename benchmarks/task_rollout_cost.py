"""What one optimizer candidate costs in the twin, per paper task, and what a full bench costs.

For each task of the ``paper`` suite the script builds the optimizer's problem as a caster run
does (docs/optimization.md), from the twin's own rollout of the task's scripted reference
standing in for a video: the reference is rolled out once in the pipeline's simulator
(``pipelines/caster.yaml``: ``stages.simulator``), the objects' poses become the tracks of one
video, the ``caster`` feature extractor fits its reference on them,
:func:`caster_core.seeding.seed_from_tracks` seeds the targets' trajectory and
:class:`caster_core.twin_problem.TwinProblem` scores a batch of ``--rows`` candidates drawn
like CEM's first population (the seed, the zero change, plus ``init_std`` times the bound width
of Gaussian noise, clipped to the bounds).

Per task it reports:

- ``s_per_row``: wall seconds of ``TwinProblem.evaluate`` per candidate: ``ik_s_per_row``
  (the parameterization's spline and IK, timed alone on a batch of the optimizer's population
  size, since IK iterates a batch's rows together) plus ``twin_s_per_row`` (the rest of
  ``evaluate`` over the ``--rows`` batch: rollout, features, constraints, per row); the fastest
  of ``--repeats`` runs;
- ``split``: where that time goes, from one run under ``cProfile``: ``rollout`` (the rows'
  ``mujoco.rollout`` calls on the simulator's thread pool), ``ik`` (the parameterization's spline and IK to joint targets),
  ``features`` (feature extractor and cost), ``sim_python`` (the simulator plugin's own Python
  around ``mujoco.rollout``: controls, reductions, divergence checks) and ``other``; as shares
  of the profiled total;
- ``physics``: MuJoCo's own timers (``mjTIMER_*``) over a single-threaded replay of the
  seed's controls step by step: shares of the step time spent in collision (broad and narrow
  phase), building constraints, solving them, and the rest; plus the mean contacts and
  constraint rows per step.

The projection of a full ``caster bench`` (3 methods x 12 tasks, ``transfer`` and ``optimizer``
blocks of ``pipelines/caster.yaml``): per task ``2 x (runs x (iterations x population +
executions)) x s_per_row`` for the two searching methods, ``runs x executions x s_per_row`` for
Retarget, plus the task's perception once (videos, validation, tracking; shared by the
methods): ``--perception-videos`` videos generated and validated with the pipeline's plugins,
scaled to its ``num_videos``. ``--budget PxI`` projects another CEM budget.

Prints readable lines, then as its last line one JSON object.

    .venv/bin/python benchmarks/task_rollout_cost.py [--tasks pour_cup,close_lid] [--rows 8]
        [--repeats 1] [--no-profile] [--no-physics] [--sleep on|off|pipeline] [--sim FIELD=VALUE]
        [--perception-videos 2] [--budget 16x8]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from caster_core.kinematics import RobotKinematics
from caster_core.pipeline.transfer import JOINT_LIMIT_TOLERANCE_RAD
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.seeding import seed_from_tracks
from caster_core.specs import TaskSpec, TransferSpec
from caster_core.twin_problem import TwinProblem
from caster_core.types import ObjectTrack

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "caster.yaml"


def pipeline_settings(path: Path) -> dict[str, Any]:
    """The simulator block, transfer protocol and CEM budget of a pipeline file."""
    data = yaml.safe_load(path.read_text())
    stages = data["stages"]
    sim = {k: v for k, v in stages["simulator"].items() if k != "plugin"}
    opt = stages["optimizer"]
    return {
        "simulator": sim,
        "num_videos": int(data.get("num_videos", 20)),
        "video_generator": stages["video_generator"],
        "validator": stages["validator"],
        "transfer": TransferSpec.model_validate(data.get("transfer", {})),
        "population": int(opt["population"]),
        "iterations": int(opt["iterations"]),
        "init_std": float(opt["init_std"]),
        "feature_extractor": stages["feature_extractor"]["plugin"],
    }


def tracks_of(rollout: Any) -> dict[str, ObjectTrack]:
    """Row 0 of a rollout as one video's tracks: every object seen in every frame."""
    T = rollout.num_steps
    return {name: ObjectTrack(poses_W=rollout.object_poses[0, :, m], visibility=np.ones(T, bool), confidence=np.ones(T))
            for m, name in enumerate(rollout.object_names)}


def build_problem(registry: Registry, task: TaskSpec, simulator: Any, q_ref: np.ndarray, g_ref: np.ndarray,
                  settings: dict[str, Any]) -> tuple[TwinProblem, np.ndarray]:
    """The optimizer's TwinProblem of ``task`` seeded from the twin's rollout of its reference,
    and the seed vector ``(D,)``."""
    simulator.load(task.scene)
    rollout = simulator.rollout(q_ref[None], g_ref[None], task.clock.fps)
    if bool(rollout.unstable[0]):
        raise RuntimeError(f"{task.name}: the reference is unstable in the twin")
    tracks = tracks_of(rollout)
    extractor = registry.create(Kind.FEATURE_EXTRACTOR, settings["feature_extractor"])
    reference = extractor.fit([tracks], task)
    kinematics = RobotKinematics.load(task.scene.robot.name)
    transfer = settings["transfer"]
    seed = seed_from_tracks(tracks, task.scene, task.handled_objects, task.clock, kinematics)
    box = transfer.search_box
    parameterization = seed.parameterization(transfer.control_points, position_range_m=box.position_m,
                                             rotation_range_rad=box.rotation_rad, time_range_s=box.time_s)
    simulator.load(task.scene)
    problem = TwinProblem(parameterization=parameterization, kinematics=kinematics, simulator=simulator,
                          feature_extractor=extractor, reference=reference, task=task,
                          joint_limit_tolerance_rad=JOINT_LIMIT_TOLERANCE_RAD)
    return problem, parameterization.zero


def population(problem: TwinProblem, seed_vector: np.ndarray, rows: int, init_std: float, seed: int) -> np.ndarray:
    """``(rows, D)``: row 0 the seed, the rest the seed plus ``init_std`` x bound width noise."""
    bounds = problem.bounds
    width = bounds.upper - bounds.lower
    noise = np.random.default_rng(seed).standard_normal((rows, seed_vector.shape[0])) * init_std * width
    noise[0] = 0.0
    return bounds.clip(seed_vector[None] + noise)


def _profile_split(stats: pstats.Stats) -> dict[str, float]:
    """Shares of the profiled ``evaluate`` call by where the time went (see the docstring)."""
    raw: dict[Any, Any] = stats.stats  # type: ignore[attr-defined]

    def cumulative(predicate: Any) -> float:
        return sum(v[3] for k, v in raw.items() if predicate(k))

    total = cumulative(lambda k: k[2] == "evaluate_detailed" and k[0].endswith("twin_problem.py"))
    # The rows run on the simulator's thread pool, which the profiler (main thread only) does
    # not see: its _run_rows, dispatching the rows and waiting for them, is the rollout time.
    mj = cumulative(lambda k: k[2] == "_run_rows" and "caster_mujoco" in k[0])
    sim = cumulative(lambda k: k[2] == "_simulate" and "caster_mujoco" in k[0])
    ik = cumulative(lambda k: k[2] == "plan_joint_targets" and k[0].endswith("trajectory.py"))
    feats = cumulative(lambda k: k[2] == "features" and "twin_problem" not in k[0]) + cumulative(
        lambda k: k[2] == "weighted_feature_cost")
    split = {"rollout": mj, "ik": ik, "features": feats, "sim_python": max(sim - mj, 0.0)}
    split["other"] = max(total - sum(split.values()), 0.0)
    return {k: round(v / total, 4) if total > 0 else 0.0 for k, v in split.items()} | {"profiled_s": round(total, 3)}


def _ik_seconds(problem: TwinProblem, x: np.ndarray) -> float:
    """Wall seconds of the parameterization's spline and IK for candidates ``x`` ``(B, D)``."""
    start = time.perf_counter()
    problem.parameterization.joint_targets(x, problem._kinematics, problem._X_WB, problem._q_start)
    return time.perf_counter() - start


def physics_split(simulator: Any, problem: TwinProblem, x: np.ndarray) -> dict[str, float]:
    """MuJoCo's timers over a single-threaded step-by-step replay of candidate ``x`` ``(D,)``."""
    import mujoco

    plan = problem.parameterization.joint_targets(x[None], problem._kinematics, problem._X_WB, problem._q_start)
    q = np.clip(plan.joint_targets, problem._kinematics.lower, problem._kinematics.upper)
    g = np.clip(plan.gripper_targets, 0.0, 1.0)
    simulator.restore(problem._state)
    model = simulator.model
    data = mujoco.MjData(model)
    state, warm = simulator.initial_state()
    mujoco.mj_setState(model, data, state, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))
    data.qacc_warmstart[:] = warm
    control = simulator.controls(q, g, problem.parameterization.fps)[0]
    contacts = rows = 0
    mujoco.set_mjcb_time(time.perf_counter)
    try:
        for u in control:
            data.ctrl[:] = u
            mujoco.mj_step(model, data)
            contacts += data.ncon
            rows += data.nefc
    finally:
        mujoco.set_mjcb_time(None)
    t = mujoco.mjtTimer
    seconds = {name: float(data.timer[int(getattr(t, f"mjTIMER_{name.upper()}"))].duration)
               for name in ("step", "col_broad", "col_narrow", "pos_make", "constraint")}
    step = seconds["step"] or 1.0
    collision = seconds["col_broad"] + seconds["col_narrow"]
    return {
        "step_us": round(1e6 * step / len(control), 1),
        "collision": round(collision / step, 4),
        "make_constraints": round(seconds["pos_make"] / step, 4),
        "solver": round(seconds["constraint"] / step, 4),
        "rest": round(max(step - collision - seconds["pos_make"] - seconds["constraint"], 0.0) / step, 4),
        "contacts_per_step": round(contacts / len(control), 1),
        "constraint_rows_per_step": round(rows / len(control), 1),
    }


def measure_perception(registry: Registry, task: TaskSpec, settings: dict[str, Any], videos: int) -> float:
    """Seconds per task of the pipeline's perception: ``videos`` videos generated (seeds 100..)
    and validated with the pipeline's plugins, scaled to its ``num_videos``. The tracker stage
    costs nothing more: it gets the validator's tracks of the kept videos (caster_core.trackmemo)."""
    def plugin(kind: Kind, block: dict[str, Any]) -> Any:
        return registry.create(kind, block["plugin"], {k: v for k, v in block.items() if k != "plugin"})

    simulator = registry.create(Kind.SIMULATOR, "mujoco", settings["simulator"])
    try:
        simulator.load(task.scene)
        observation = simulator.render(task.scene.cameras[0].name)
    finally:
        simulator.close()
    generator = plugin(Kind.VIDEO_GENERATOR, settings["video_generator"])
    validator = plugin(Kind.VALIDATOR, settings["validator"])
    start = time.perf_counter()
    for seed in range(100, 100 + videos):
        video = generator.generate(task, observation, seed, task.clock.num_frames, task.clock.fps)
        validator.validate(video, task, observation)
    return (time.perf_counter() - start) / videos * settings["num_videos"]


def measure_task(registry: Registry, suite: Any, name: str, settings: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    task = suite.load(name)
    q_ref, g_ref = (np.asarray(a, float) for a in suite.reference(name))
    simulator = registry.create(Kind.SIMULATOR, "mujoco", settings["simulator"])
    try:
        problem, seed_vector = build_problem(registry, task, simulator, q_ref, g_ref, settings)
        x = population(problem, seed_vector, args.rows, settings["init_std"], args.seed)
        best = ik_small = ik_population = np.inf
        evaluation = None
        pop = population(problem, seed_vector, settings["population"], settings["init_std"], args.seed)
        for _ in range(args.repeats):
            start = time.perf_counter()
            evaluation = problem.evaluate(x)
            best = min(best, time.perf_counter() - start)
            ik_small = min(ik_small, _ik_seconds(problem, x))
            ik_population = min(ik_population, _ik_seconds(problem, pop))
        assert evaluation is not None
        # IK runs the rows of a batch together, so its cost per row is taken at the optimizer's
        # population size; the rest of a row's cost does not depend on the batch.
        ik_row = ik_population / pop.shape[0]
        twin_row = max(best - ik_small, 0.0) / args.rows
        out: dict[str, Any] = {
            "task": name,
            "s_per_row": round(ik_row + twin_row, 4),
            "ik_s_per_row": round(ik_row, 4),
            "twin_s_per_row": round(twin_row, 4),
            "frames": task.clock.num_frames,
            "objects": len(simulator.object_names),
            "unstable_rows": int(np.sum(evaluation.violations[:, -1] > 0)),
            "seed_cost": round(float(evaluation.costs[0]), 5),
        }
        if args.profile:
            profiler = cProfile.Profile()
            profiler.enable()
            problem.evaluate(x)
            profiler.disable()
            out["split"] = _profile_split(pstats.Stats(profiler))
        if args.physics:
            out["physics"] = physics_split(simulator, problem, x[0])
        return out
    finally:
        simulator.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="", help="comma-separated paper tasks (default: all)")
    parser.add_argument("--rows", type=int, default=8, help="candidates per evaluate call")
    parser.add_argument("--repeats", type=int, default=1, help="timed evaluate calls per task (fastest counts)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sleep", choices=("pipeline", "on", "off"), default="pipeline",
                        help="the simulator's sleep setting (default: as pipelines/caster.yaml)")
    parser.add_argument("--sim", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a simulator config field (YAML value), e.g. --sim wall_clearance_m=0.0005")
    parser.add_argument("--perception-videos", type=int, default=2,
                        help="videos per task generated and validated to measure perception (scaled to the pipeline's "
                             "num_videos); 0 = take --perception-s")
    parser.add_argument("--perception-s", type=float, default=120.0,
                        help="with --perception-videos 0: seconds per task of videos, validation and tracking")
    parser.add_argument("--budget", default="", metavar="PxI",
                        help="CEM population x iterations to project (default: the pipeline's), e.g. 16x8")
    parser.add_argument("--no-profile", dest="profile", action="store_false", help="skip the cProfile split")
    parser.add_argument("--no-physics", dest="physics", action="store_false", help="skip the MuJoCo timer split")
    args = parser.parse_args()

    settings = pipeline_settings(PIPELINE)
    if args.budget:
        settings["population"], settings["iterations"] = (int(v) for v in args.budget.lower().split("x"))
    if args.sleep != "pipeline":
        settings["simulator"] = {**settings["simulator"], "sleep": args.sleep == "on"}
    for item in args.sim:
        field, _, value = item.partition("=")
        settings["simulator"] = {**settings["simulator"], field: yaml.safe_load(value)}
    registry = Registry.discover()
    suite = registry.create(Kind.TASK_SUITE, "paper")
    names = [n for n in args.tasks.split(",") if n] or sorted(suite.names())
    transfer = settings["transfer"]
    per_search = transfer.runs * (settings["iterations"] * settings["population"] + transfer.executions)
    per_replay = transfer.runs * transfer.executions

    results = []
    for name in names:
        r = measure_task(registry, suite, name, settings, args)
        r["perception_s"] = round(measure_perception(registry, suite.load(name), settings, args.perception_videos)
                                  if args.perception_videos > 0 else args.perception_s, 1)
        r["bench_s"] = round((2 * per_search + per_replay) * r["s_per_row"] + r["perception_s"], 1)
        results.append(r)
        line = (f"{name:24s} {r['s_per_row']:8.4f} s/row (ik {r['ik_s_per_row']:.4f})  "
                f"perception {r['perception_s']:6.1f} s  bench {r['bench_s'] / 60:7.1f} min")
        if "split" in r:
            line += "  " + " ".join(f"{k}={v:.2f}" for k, v in r["split"].items() if k != "profiled_s")
        if "physics" in r:
            p = r["physics"]
            line += (f"  | step {p['step_us']:.0f} us: collision {p['collision']:.2f} make {p['make_constraints']:.2f} "
                     f"solver {p['solver']:.2f}, {p['contacts_per_step']:.0f} contacts")
        print(line, flush=True)

    total = sum(r["bench_s"] for r in results)
    dominant = max(results, key=lambda r: r["bench_s"])
    print(f"projected full bench: {total / 60:.1f} min ({dominant['task']} the largest: {dominant['bench_s'] / 60:.1f} min)")
    print(json.dumps({
        "projected_bench_min": round(total / 60, 2),
        "dominant_task": dominant["task"],
        "rollouts_per_searching_method_and_task": per_search,
        "rollouts_per_replay_method_and_task": per_replay,
        "tasks": results,
        "settings": {"rows": args.rows, "repeats": args.repeats, "simulator": settings["simulator"],
                     "perception_videos": args.perception_videos, "population": settings["population"],
                     "iterations": settings["iterations"], "runs": transfer.runs, "executions": transfer.executions},
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version()},
    }))


if __name__ == "__main__":
    main()
