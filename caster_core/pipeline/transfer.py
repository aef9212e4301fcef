"""The optimizer stage: retained videos -> video-seeded constrained optimization in the twin ->
trajectories executed in perturbed evaluation worlds (docs/evaluation.md).

One item per run (``run_000`` ...). Run ``r`` takes the ``r``-th retained video:

1. its reference: the stage's shared one, or, for a feature extractor with the capability
   ``single_video`` (Mimic, Retarget), one fitted on this video alone;
2. its seed: :func:`caster_core.seeding.seed_from_tracks` on the video's tracks of the task's
   targets (particles aside): what the video shows, done by the robot. A method with a physics
   check (a searching optimizer) first rolls the seed out in the twin and tries the next best
   grasps of an object the twin does not show held (:func:`checked_in_twin`);
3. the optimizer minimizes the :class:`~caster_core.twin_problem.TwinProblem` over smooth
   changes of the seed (:class:`~caster_core.residual.ResidualParameterization`, bounds
   ``transfer.search_box``), starting from the seed itself (the zero vector);
4. ``executions`` candidates are drawn (:func:`caster_core.evaluation.select_for_execution`)
   from the feasible lowest-cost ``quantile`` of the final population. An optimizer without
   the ``search`` capability (``replay``: the Retarget baseline) has no population to choose
   from and no physics check: its one trajectory, the seed, is executed as it is;
5. each is executed once in its own evaluation world (:func:`caster_core.evaluation.perturb_scene`,
   seeded by the pipeline seed, the run and the execution, so every method meets the same
   worlds) by a fresh instance of the simulator stage's plugin, and judged by the task's
   success predicate; a failed execution is put down to the stage it failed at
   (:func:`caster_core.failures.classify_execution`).

A run that cannot produce a trajectory (no video for it, no track of the target, a seed that
cannot be built, no feasible candidate) is a failure with its reason.

Files per run: ``<run>.npz`` (the seed's TCP path and gripper command, the final population with costs and total
violations, the best candidate, the history columns, the selected rows), ``<run>.json`` (what
happened, in words and numbers), and per execution ``<run>_exec_<e>.npz/.json``: the chosen
trajectory in the format of docs/trajectory-format.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.errors import CasterError
from caster_core.evaluation import apply_perturbation, draw_perturbation, select_for_execution
from caster_core.failures import classify_execution, target_stage
from caster_core.kinematics import RobotKinematics
from caster_core.pipeline.rundir import write_json, write_npz
from caster_core.predicates import evaluate_rollout
from caster_core.robots import robot_description
from caster_core.scene import SceneSpec
from caster_core.seeding import Seed, seed_from_tracks
from caster_core.specs import TaskSpec, TransferSpec
from caster_core.trajectoryfile import RobotTrajectory, write_trajectory
from caster_core.twin_problem import TwinProblem
from caster_core.types import FeatureReference, ObjectTrack, OptResult, RolloutBatch

__all__ = ["TransferContext", "checked_in_twin", "evaluation_world_seed", "execute_in_world", "run_item",
           "run_transfer"]


def run_item(index: int) -> str:
    return f"run_{index:03d}"


def execution_rank(execution: Mapping[str, Any]) -> tuple[bool, float]:
    """Sort key of an execution record (``run_XXX.json``'s ``executions``): the best comes first,
    a success before a failure, then the lower cost (the one ``best_rollout.mp4`` shows)."""
    return not execution["success"], float(execution["cost"])


def evaluation_world_seed(seed: int, run: int, execution: int) -> np.random.Generator:
    """The generator of execution ``execution`` of run ``run``'s evaluation world: it depends on
    the pipeline seed, the run and the execution only, so every method meets the same worlds."""
    return np.random.default_rng([seed, run, execution])


JOINT_LIMIT_TOLERANCE_RAD = 0.005
"""How far (rad) the twin's joints may pass a limit before a rollout counts as violating it:
the arm's position servo overshoots targets that IK clamped to a limit by about 0.1 mrad, which
is no violation a real controller would notice."""


@dataclass(frozen=True, eq=False)
class TransferContext:
    """What every run needs. ``videos`` the retained video seeds in order, ``tracks`` their
    tracks, ``reference`` the stage's shared reference; ``twin`` the simulator stage's loaded
    plugin; ``new_simulator`` builds a fresh one for an evaluation world; ``fit_one`` fits the
    feature extractor on one video's tracks when it is ``single_video``, else None. ``task`` is
    what the twin holds (its scene built from the picture with a twin builder), ``judged`` the
    task file's, whose scene the evaluation worlds perturb (the same task without one)."""

    task: TaskSpec
    judged: TaskSpec
    transfer: TransferSpec
    seed: int
    videos: tuple[int, ...]
    tracks: Mapping[int, Mapping[str, ObjectTrack]]
    reference: FeatureReference
    twin: Any
    feature_extractor: Any
    new_simulator: Callable[[], Any]
    fit_one: Callable[[Mapping[str, ObjectTrack]], FeatureReference] | None
    searches: bool


def _history_arrays(result: OptResult) -> dict[str, np.ndarray]:
    h = result.history
    return {f"history_{name}": getattr(h, name) for name in ("best_cost", "best_violation", "mean_cost", "feasible_fraction", "evaluations")}


def _failed(folder: Path, item: str, record: dict[str, Any], reason: str) -> list[Path]:
    record.update(status="failed", reason=reason, executions=[], success_rate=0.0)
    path = folder / f"{item}.json"
    write_json(path, record)
    return [path]


def _twin_stage(ctx: TransferContext, state: Any, seed: Seed, name: str, kinematics: RobotKinematics) -> str | None:
    """What the twin says of ``name`` under the unchanged seed: None when it is held and carried,
    else ``grasp_missed`` or ``dropped`` (:func:`caster_core.failures.target_stage`)."""
    ctx.twin.restore(state)
    q = np.clip(seed.plan.joint_targets, kinematics.lower, kinematics.upper)
    rollout = ctx.twin.rollout(q, np.clip(seed.plan.gripper_targets, 0.0, 1.0), ctx.task.clock.fps)
    if bool(rollout.unstable[0]):
        return "unstable"
    j = rollout.object_names.index(name)
    return target_stage(ctx.task, name, rollout.object_poses[0, :, j], rollout.ee_poses[0], seed.plan.gripper_targets[0])


def checked_in_twin(ctx: TransferContext, seed: Seed, build: Callable[[dict[str, int]], Seed],
                    kinematics: RobotKinematics) -> tuple[Seed, list[dict[str, Any]]]:
    """The physics check of the grasps (methods with a searching optimizer): each carried object
    of ``seed``, in order, is tried with its best grasps (``build(ranks)`` makes the seed with
    the grasp ``ranks[name]`` of each, at most ``transfer.grasp_trials`` per object) until the
    twin shows it held and carried; an object no tried grasp holds keeps its best-ranked one.
    Returns the seed and one record per trial."""
    state = ctx.twin.snapshot()
    ranks: dict[str, int] = {}
    trials: list[dict[str, Any]] = []
    try:
        for segment in [s for s in seed.segments if s.kind == "carry"]:
            name = segment.object
            held = False
            for rank in range(min(ctx.transfer.grasp_trials, segment.grasps_available)):
                try:
                    trial = seed if rank == 0 and not ranks else build({**ranks, name: rank})
                except CasterError as exc:
                    trials.append({"object": name, "grasp_rank": rank, "held": False, "stage": f"no seed: {exc.message}"})
                    continue
                stage = _twin_stage(ctx, state, trial, name, kinematics)
                chosen = next(s for s in trial.segments if s.object == name)
                trials.append({"object": name, "grasp_rank": rank, "grasp": chosen.grasp.candidate.kind if chosen.grasp else None,
                               "held": stage is None, "stage": stage})
                if stage is None:
                    seed, ranks[name], held = trial, rank, True
                    break
            if not held:
                ranks[name] = 0
                seed = build(dict(ranks))
    finally:
        ctx.twin.restore(state)
    return seed, trials


def run_transfer(ctx: TransferContext, optimizer: Any, index: int, folder: Path) -> list[Path]:
    """Run ``index`` (module docstring) with ``optimizer``; writes its files into ``folder``."""
    task, transfer = ctx.task, ctx.transfer
    item = run_item(index)
    record: dict[str, Any] = {"run": index, "video_seed": None, "targets": list(task.handled_objects)}
    if index >= len(ctx.videos):
        return _failed(folder, item, record, f"no retained video for run {index} ({len(ctx.videos)} retained)")
    video = ctx.videos[index]
    record["video_seed"] = video
    tracks = ctx.tracks[video]
    objects = [name for name in task.handled_objects if name in tracks]
    if not objects:
        return _failed(folder, item, record, f"the video has no track of the targets {list(task.handled_objects)}")
    files: list[Path] = []
    reference = ctx.reference
    if ctx.fit_one is not None:
        reference = ctx.fit_one(tracks)
        from caster_core.pipeline.artifacts import save_reference

        files += save_reference(folder, f"{item}.reference", reference)
    kinematics = RobotKinematics.load(task.scene.robot.name)

    def build(ranks: dict[str, int]) -> Seed:
        return seed_from_tracks(tracks, task.scene, objects, task.clock, kinematics, grasp_rank=ranks)

    try:
        seed = build({})
        trials: list[dict[str, Any]] = []
        if ctx.searches:
            seed, trials = checked_in_twin(ctx, seed, build, kinematics)
    except CasterError as exc:
        return files + _failed(folder, item, record, f"no seed trajectory: {exc.message}")
    box = transfer.search_box
    parameterization = seed.parameterization(transfer.control_points, position_range_m=box.position_m,
                                             rotation_range_rad=box.rotation_rad, time_range_s=box.time_s)
    record["seed"] = {**seed.to_dict(), "grasp_trials": trials}
    problem = TwinProblem(parameterization=parameterization, kinematics=kinematics, simulator=ctx.twin,
                          feature_extractor=ctx.feature_extractor, reference=reference, task=task,
                          joint_limit_tolerance_rad=JOINT_LIMIT_TOLERANCE_RAD)
    result = optimizer.minimize(problem, parameterization.zero, ctx.seed + index)
    record.update(constraints=list(problem.constraint_names), best_cost=result.best_cost,
                  best_violation=result.best_violation, evaluations=int(result.history.evaluations[-1]))
    if ctx.searches:
        chosen = select_for_execution(result, transfer.executions, transfer.quantile,
                                      seed=np.random.default_rng([ctx.seed, index]))
    else:
        chosen = np.zeros(transfer.executions, dtype=np.intp)  # the replayed trajectory, no physics check
    npz = folder / f"{item}.npz"
    write_npz(npz, seed_path=seed.tcp_path, seed_gripper=seed.gripper_command(), population=result.population,
              costs=result.costs, violations=result.violations, best=result.best, chosen=np.asarray(chosen, dtype=np.int64),
              **_history_arrays(result))
    files.append(npz)
    if len(chosen) == 0:
        return files + _failed(folder, item, record, "no feasible candidate in the final population")
    plan = parameterization.joint_targets(result.population[chosen], kinematics, task.scene.robot.base_pose, kinematics.home)
    robot = robot_description(task.scene.robot.name)
    executions = []
    judged = ctx.judged
    for e, row in enumerate(chosen):
        perturbation = draw_perturbation(judged.scene, evaluation_world_seed(ctx.seed, index, e), transfer.evaluation_world)
        rollout = execute_in_world(ctx.new_simulator, apply_perturbation(judged.scene, perturbation),
                                   plan.joint_targets[e:e + 1], plan.gripper_targets[e:e + 1], task.clock.fps)
        report = evaluate_rollout(judged.success, judged, rollout) if judged.success is not None else None
        success = bool(report.passed[0]) if report is not None else None
        trajectory = RobotTrajectory.from_plan(plan, e, robot, task.clock.fps, task.scene.robot.base_pose,
                                               provenance={"run": index, "execution": e, "video_seed": video,
                                                           "population_row": int(row), "cost": float(result.costs[row])})
        files += write_trajectory(folder / f"{item}_exec_{e}", trajectory)
        executions.append({
            "execution": e, "population_row": int(row), "cost": float(result.costs[row]),
            "violation": float(result.violations[row]), "ik_success": bool(plan.ik_success[e]),
            "ik_error_m": float(plan.ik_error_m[e]), "ik_error_rad": float(plan.ik_error_rad[e]),
            "success": success, "reason": report.explain(0) if report is not None else "the task has no success predicate",
            "failure": classify_execution(judged, rollout, plan.gripper_targets[e], ik_error_m=float(plan.ik_error_m[e]),
                                          ik_error_rad=float(plan.ik_error_rad[e])),
            "unstable": bool(rollout.unstable[0]), "world": perturbation.to_dict(),
        })
    record.update(status="executed", executions=executions,
                  success_rate=float(np.mean([bool(x["success"]) for x in executions])))
    path = folder / f"{item}.json"
    write_json(path, record)
    return [*files, path]


def execute_in_world(new_simulator: Callable[[], Any], world: SceneSpec, joint_targets: np.ndarray,
                     gripper_targets: np.ndarray, fps: float) -> RolloutBatch:
    """Roll joint targets ``(B, T, J)`` and gripper commands ``(B, T)`` out in a fresh simulator
    loaded with ``world`` (closed afterwards)."""
    simulator = new_simulator()
    try:
        simulator.load(world)
        return simulator.rollout(joint_targets, gripper_targets, fps)
    finally:
        close = getattr(simulator, "close", None)
        if callable(close):
            close()
