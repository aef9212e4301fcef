"""The optimizer stage: retained videos -> video-seeded constrained optimization in the twin ->
trajectories executed in perturbed evaluation worlds (docs/evaluation.md).

One item per run (``run_000`` ...). Run ``r`` takes the ``r``-th retained video:

1. its reference: the stage's shared one, or, for a feature extractor with the capability
   ``single_video`` (Mimic, Retarget), one fitted on this video alone;
2. its seed: :func:`caster_core.seeding.seed_from_track` on the video's track of the task's
   first target (the initial decision vector of :class:`~caster_core.trajectory.TrajectoryParameterization`);
   the run's search box allows the seed's rotations plus a margin (:func:`fitted_to_seed`);
3. the optimizer minimizes the :class:`~caster_core.twin_problem.TwinProblem` from that seed;
4. ``executions`` candidates are drawn (:func:`caster_core.evaluation.select_for_execution`)
   from the feasible lowest-cost ``quantile`` of the final population. An optimizer without
   the ``search`` capability (``replay``: the Retarget baseline) has no population to choose
   from and no physics check: its one trajectory is executed as it is;
5. each is executed once in its own evaluation world (:func:`caster_core.evaluation.perturb_scene`,
   seeded by the pipeline seed, the run and the execution, so every method meets the same
   worlds) by a fresh instance of the simulator stage's plugin, and judged by the task's
   success predicate.

A run that cannot produce a trajectory (no video for it, no track of the target, a seed that
cannot be built, no feasible candidate) is a failure with its reason.

Files per run: ``<run>.npz`` (the seed vector, the final population with costs and total
violations, the best candidate, the history columns, the selected rows), ``<run>.json`` (what
happened, in words and numbers), and per execution ``<run>_exec_<e>.npz/.json``: the chosen
trajectory in the format of docs/trajectory-format.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.errors import CasterError
from caster_core.evaluation import apply_perturbation, draw_perturbation, select_for_execution
from caster_core.kinematics import RobotKinematics
from caster_core.pipeline.rundir import write_json, write_npz
from caster_core.predicates import evaluate_rollout
from caster_core.robots import robot_description
from caster_core.seeding import seed_from_track
from caster_core.specs import TaskSpec, TransferSpec
from caster_core.trajectory import TrajectoryParameterization
from caster_core.trajectoryfile import RobotTrajectory, write_trajectory
from caster_core.twin_problem import TwinProblem
from caster_core.types import FeatureReference, ObjectTrack, OptResult

__all__ = ["TransferContext", "evaluation_world_seed", "parameterization_for", "fitted_to_seed", "run_item", "run_transfer"]


def run_item(index: int) -> str:
    return f"run_{index:03d}"


def evaluation_world_seed(seed: int, run: int, execution: int) -> np.random.Generator:
    """The generator of execution ``execution`` of run ``run``'s evaluation world: it depends on
    the pipeline seed, the run and the execution only, so every method meets the same worlds."""
    return np.random.default_rng([seed, run, execution])


MIN_TILT_RAD = 0.5
MIN_YAW_RAD = math.pi / 2
ROTATION_MARGIN_RAD = 0.3
JOINT_LIMIT_TOLERANCE_RAD = 0.005
"""How far (rad) the twin's joints may pass a limit before a rollout counts as violating it:
the arm's position servo overshoots targets that IK clamped to a limit by about 0.1 mrad, which
is no violation a real controller would notice."""


def parameterization_for(task: TaskSpec, transfer: TransferSpec, tilt_rad: float = math.pi,
                         yaw_rad: float = math.pi) -> TrajectoryParameterization:
    """The decision vector of the task's trajectories: ``transfer.control_points`` over the
    table top (:meth:`TrajectoryParameterization.over_table`) on the task's clock, the TCP
    within ``tilt_rad`` of pointing down and ``yaw_rad`` of turning about the vertical."""
    table = task.scene.table
    return TrajectoryParameterization.over_table(
        transfer.control_points, table_center_xy=table.center, table_size_xy=table.size, table_height_m=table.height,
        num_frames=task.clock.num_frames, fps=task.clock.fps, tilt_rad=tilt_rad, yaw_rad=yaw_rad,
    )


def fitted_to_seed(task: TaskSpec, transfer: TransferSpec, seed_vector: np.ndarray) -> TrajectoryParameterization:
    """The search box of a run: rotations within ``ROTATION_MARGIN_RAD`` more than the seed
    uses (at least ``MIN_TILT_RAD`` of tilt and ``MIN_YAW_RAD`` of yaw, at most pi), so a pour
    that tips the vessel 2 rad can be searched and a top-down pick is not given room to flip."""
    rho = seed_vector[: 6 * transfer.control_points].reshape(transfer.control_points, 6)[:, 3:]
    tilt = min(math.pi, max(MIN_TILT_RAD, float(np.abs(rho[:, :2]).max()) + ROTATION_MARGIN_RAD))
    yaw = min(math.pi, max(MIN_YAW_RAD, float(np.abs(rho[:, 2]).max()) + ROTATION_MARGIN_RAD))
    return parameterization_for(task, transfer, tilt, yaw)


@dataclass(frozen=True, eq=False)
class TransferContext:
    """What every run needs. ``videos`` the retained video seeds in order, ``tracks`` their
    tracks, ``reference`` the stage's shared reference; ``twin`` the simulator stage's loaded
    plugin; ``new_simulator`` builds a fresh one for an evaluation world; ``fit_one`` fits the
    feature extractor on one video's tracks when it is ``single_video``, else None."""

    task: TaskSpec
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


def run_transfer(ctx: TransferContext, optimizer: Any, index: int, folder: Path) -> list[Path]:
    """Run ``index`` (module docstring) with ``optimizer``; writes its files into ``folder``."""
    task, transfer = ctx.task, ctx.transfer
    item = run_item(index)
    record: dict[str, Any] = {"run": index, "video_seed": None, "target": task.targets[0]}
    if index >= len(ctx.videos):
        return _failed(folder, item, record, f"no retained video for run {index} ({len(ctx.videos)} retained)")
    video = ctx.videos[index]
    record["video_seed"] = video
    target = task.targets[0]
    tracks = ctx.tracks[video]
    if target not in tracks:
        return _failed(folder, item, record, f"the video has no track of the target '{target}'")
    files: list[Path] = []
    reference = ctx.reference
    if ctx.fit_one is not None:
        reference = ctx.fit_one(tracks)
        from caster_core.pipeline.artifacts import save_reference

        files += save_reference(folder, f"{item}.reference", reference)
    kinematics = RobotKinematics.load(task.scene.robot.name)
    try:
        seed = seed_from_track(tracks[target], task.scene, target, parameterization_for(task, transfer), kinematics)
    except CasterError as exc:
        return files + _failed(folder, item, record, f"no seed trajectory: {exc.message}")
    parameterization = fitted_to_seed(task, transfer, seed.vector)
    record["seed"] = {"tilt_bound_rad": parameterization.rotation_upper[0], "yaw_bound_rad": parameterization.rotation_upper[2],
                      "grasp_time_s": seed.grasp_time_s, "release_time_s": seed.release_time_s
                      if math.isfinite(seed.release_time_s) else None, "ik_success": seed.diagnostics.ik_success,
                      "fit_error_m": seed.diagnostics.fit_error_m, "time_shift_s": seed.diagnostics.time_shift_s}
    problem = TwinProblem(parameterization=parameterization, kinematics=kinematics, simulator=ctx.twin,
                          feature_extractor=ctx.feature_extractor, reference=reference, task=task,
                          joint_limit_tolerance_rad=JOINT_LIMIT_TOLERANCE_RAD)
    result = optimizer.minimize(problem, parameterization.bounds.clip(seed.vector), ctx.seed + index)
    record.update(constraints=list(problem.constraint_names), best_cost=result.best_cost,
                  best_violation=result.best_violation, evaluations=int(result.history.evaluations[-1]))
    if ctx.searches:
        chosen = select_for_execution(result, transfer.executions, transfer.quantile,
                                      seed=np.random.default_rng([ctx.seed, index]))
    else:
        chosen = np.zeros(transfer.executions, dtype=np.intp)  # the replayed trajectory, no physics check
    npz = folder / f"{item}.npz"
    write_npz(npz, seed=seed.vector, population=result.population, costs=result.costs, violations=result.violations,
              best=result.best, chosen=np.asarray(chosen, dtype=np.int64), **_history_arrays(result))
    files.append(npz)
    if len(chosen) == 0:
        return files + _failed(folder, item, record, "no feasible candidate in the final population")
    plan = parameterization.joint_targets(result.population[chosen], kinematics, task.scene.robot.base_pose, kinematics.home)
    robot = robot_description(task.scene.robot.name)
    executions = []
    for e, row in enumerate(chosen):
        perturbation = draw_perturbation(task.scene, evaluation_world_seed(ctx.seed, index, e), transfer.evaluation_world)
        world = apply_perturbation(task.scene, perturbation)
        simulator = ctx.new_simulator()
        try:
            simulator.load(world)
            rollout = simulator.rollout(plan.joint_targets[e:e + 1], plan.gripper_targets[e:e + 1], task.clock.fps)
        finally:
            close = getattr(simulator, "close", None)
            if callable(close):
                close()
        report = evaluate_rollout(task.success, task, rollout) if task.success is not None else None
        success = bool(report.passed[0]) if report is not None else None
        trajectory = RobotTrajectory.from_plan(plan, e, robot, task.clock.fps, task.scene.robot.base_pose,
                                               provenance={"run": index, "execution": e, "video_seed": video,
                                                           "population_row": int(row), "cost": float(result.costs[row])})
        files += write_trajectory(folder / f"{item}_exec_{e}", trajectory)
        executions.append({
            "execution": e, "population_row": int(row), "cost": float(result.costs[row]),
            "violation": float(result.violations[row]), "ik_success": bool(plan.ik_success[e]),
            "success": success, "reason": report.explain(0) if report is not None else "the task has no success predicate",
            "unstable": bool(rollout.unstable[0]), "world": perturbation.to_dict(),
        })
    record.update(status="executed", executions=executions,
                  success_rate=float(np.mean([bool(x["success"]) for x in executions])))
    path = folder / f"{item}.json"
    write_json(path, record)
    return [*files, path]
