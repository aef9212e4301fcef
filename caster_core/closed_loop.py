"""Closed-loop rollouts of a :class:`~caster_core.protocols.Policy` in the twin.

:func:`run_policy` runs one episode on the task clock: the twin loaded with the task's scene,
the robot at home, then every ``control_every_frames`` frames a control step:

1. every scene camera renders the current state; the depth is back-projected and fused into
   one cloud in ``W``, cropped to the workspace (:func:`caster_core.policy.scene_points`, with
   the policy's ``cloud_settings``): no segmentation;
2. the policy answers the TCP targets and gripper commands of the next frames
   (:class:`~caster_core.policy.PolicyStep`); the first ``control_every_frames`` are taken
   (the last held where the step has fewer);
3. inverse kinematics turns each TCP target into joint targets, each frame solved from the
   previous frame's solution (the first from the last command), within the joint limits (a
   target it cannot reach gets the nearest solution it finds, counted in ``ik_misses``);
4. the twin advances by those frames and keeps the state it ends in (Simulator capability
   ``closed_loop``).

When the policy says ``done``, the last command is held for the rest of the clock without
asking it again. The frames joined are one rollout of the whole clock, judged like
:func:`caster_core.skill_execution.execute_plan` judges a plan: the task's success predicate,
``partial`` the share of :func:`~caster_core.skill_execution.goal_parts` that hold, ``parts``.
The cost is counted in wall seconds: rendering and fusing the clouds, the policy, inverse
kinematics, physics, and the number of control steps.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_pose, pose_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.policy import CloudSettings, PolicyObservation, scene_points
from caster_core.predicates import evaluate_rollout
from caster_core.rollouts import join_pieces
from caster_core.skill_execution import goal_parts
from caster_core.specs import TaskSpec
from caster_core.types import RolloutBatch

__all__ = ["Episode", "run_policy"]

F = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Episode:
    """What :func:`run_policy` ran: ``report`` (JSON values: the verdict, the cost), the joint
    targets ``(T', J)`` and gripper targets ``(T',)`` it sent and the joined rollout (``T'`` =
    the clock's frames; fewer, and no rollout, where the twin diverged)."""

    report: dict[str, Any]
    joint_targets: F
    gripper_targets: F
    rollout: RolloutBatch | None


def run_policy(task: TaskSpec, twin: Any, policy: Any, *, control_every_frames: int = 8, seed: int = 0,
               cloud: CloudSettings | None = None, skills: Sequence[str] = (), video: Path | None = None) -> Episode:
    """One closed-loop episode of ``policy`` in ``task``'s twin (module docstring). ``seed``
    seeds the policy's episode and the clouds' subsamples; ``skills`` goes to
    ``policy.reset``; ``cloud`` (default: the policy's ``cloud_settings``) says how clouds are
    built; ``video``: an mp4 of the episode from the scene's first camera (the joined targets
    rolled out once from the start, which the pieces reproduce).

    The :class:`Episode`'s report holds ``success``, ``reason``, ``partial``, ``parts`` (as
    :func:`~caster_core.skill_execution.execute_plan`), ``done_frame`` (the frame the policy
    said done at, or None), ``ik_misses`` (targets inverse kinematics did not reach),
    ``skills_run`` (for a policy with ``running()``, the skill it names: each change with its
    frame) and ``cost``: ``control_steps`` and the wall seconds ``render_s`` (render and fuse the clouds),
    ``policy_s``, ``ik_s``, ``physics_s`` and ``wall_s`` (the whole episode)."""
    started = time.perf_counter()
    if int(control_every_frames) < 1:
        raise BadInputError(f"control_every_frames must be at least 1, got {control_every_frames}", "8 asks the policy three times a second at 24 fps")
    if not callable(getattr(twin, "advance", None)):
        raise BadInputError(f"the simulator {type(twin).__name__} cannot advance itself (capability closed_loop)",
                            "run closed-loop policies in a simulator with closed_loop, such as mujoco")
    scene = task.scene
    if not scene.cameras:
        raise BadInputError(f"task {task.name}: the scene has no cameras to observe it with", "add a camera to the scene")
    kinematics = RobotKinematics.load(scene.robot.name)
    twin.load(scene)
    if twin.num_joints != kinematics.num_joints:
        raise BadInputError(f"the simulator drives {twin.num_joints} joints, robot '{scene.robot.name}' has {kinematics.num_joints}",
                            "closed-loop control needs a simulator of the scene's robot (capability robot)")
    start_state = twin.snapshot()
    cloud = cloud or getattr(policy, "cloud_settings", None) or CloudSettings()
    X_WB = pose_to_matrix(np.asarray(scene.robot.base_pose, float))
    X_BW = np.linalg.inv(X_WB)
    fps, T = float(task.clock.fps), int(task.clock.num_frames)
    q_command = np.asarray(kinematics.home, float)
    grip_command = 0.0
    tcp_W = X_WB @ pose_to_matrix(kinematics.tcp_pose(q_command))
    policy.reset(task.prompt, int(seed), tuple(skills))
    cost = {"control_steps": 0, "render_s": 0.0, "policy_s": 0.0, "ik_s": 0.0, "physics_s": 0.0}
    pieces: list[RolloutBatch] = []
    joints: list[F] = []
    grips: list[F] = []
    running = getattr(policy, "running", None)  # a policy made of skills says which one acts
    handovers: list[dict[str, Any]] = []
    frame, done_frame, ik_misses, failure = 0, None, 0, None
    while frame < T:
        t0 = time.perf_counter()
        views = [twin.render(camera.name) for camera in scene.cameras]
        points = scene_points(views, cloud, np.random.default_rng([int(seed), frame]))
        t1 = time.perf_counter()
        step = policy.act(PolicyObservation(points, time_s=frame / fps, tcp_W=tcp_W, grip=grip_command))
        t2 = time.perf_counter()
        if callable(running) and (not handovers or handovers[-1]["skill"] != running()):
            handovers.append({"frame": frame, "skill": running()})
        n = min(int(control_every_frames), T - frame)
        take = np.minimum(np.arange(n), step.num_frames - 1)
        X_BT = np.stack([matrix_to_pose(X_BW @ X) for X in step.X_WT[take]])
        solved = kinematics.solve_ik(X_BT, q_command)
        q, g = np.asarray(solved.q), np.asarray(step.grip[take], float)
        ik_misses += int((~np.asarray(solved.success)).sum())
        t3 = time.perf_counter()
        piece = twin.advance(q, g, fps)
        t4 = time.perf_counter()
        cost["control_steps"] += 1
        cost["render_s"] += t1 - t0
        cost["policy_s"] += t2 - t1
        cost["ik_s"] += t3 - t2
        cost["physics_s"] += t4 - t3
        if bool(piece.unstable[0]):
            failure = f"the twin diverged in frames {frame}-{frame + n - 1}"
            break
        pieces.append(piece)
        joints.append(q)
        grips.append(g)
        frame += n
        q_command, grip_command = q[-1], float(g[-1])
        tcp_W = pose_to_matrix(piece.ee_poses[0, -1])
        if step.done and frame < T:
            done_frame = frame
            t0 = time.perf_counter()
            rest = T - frame
            hold_q, hold_g = np.repeat(q_command[None], rest, axis=0), np.full(rest, grip_command)
            piece = twin.advance(hold_q, hold_g, fps)
            cost["physics_s"] += time.perf_counter() - t0
            if bool(piece.unstable[0]):
                failure = f"the twin diverged in frames {frame}-{T - 1}"
                break
            pieces.append(piece)
            joints.append(hold_q)
            grips.append(hold_g)
            frame = T
    cost = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in cost.items()}
    q_all = np.concatenate(joints) if joints else np.zeros((0, kinematics.num_joints))
    g_all = np.concatenate(grips) if grips else np.zeros(0)
    if failure is not None:
        cost["wall_s"] = round(time.perf_counter() - started, 3)
        return Episode({"success": False, "reason": failure, "partial": 0.0, "parts": [], "done_frame": done_frame,
                        "ik_misses": ik_misses, "skills_run": handovers, "cost": cost}, q_all, g_all, None)
    rollout = join_pieces(pieces)
    report = evaluate_rollout(task.success, task, rollout)
    parts = [(part.label(), bool(evaluate_rollout(part, task, rollout).passed[0])) for part in goal_parts(task)]
    if video is not None and callable(getattr(twin, "save_rollout_video", None)):
        twin.restore(start_state)
        twin.save_rollout_video(video, q_all, g_all, fps, scene.cameras[0].name)
    cost["wall_s"] = round(time.perf_counter() - started, 3)
    report_json = {"success": bool(report.passed[0]), "reason": report.explain(0),
                   "partial": float(np.mean([ok for _, ok in parts])) if parts else float(report.passed[0]),
                   "parts": [{"part": label, "holds": ok} for label, ok in parts], "done_frame": done_frame,
                   "ik_misses": ik_misses, "skills_run": handovers, "cost": cost}
    return Episode(report_json, q_all, g_all, rollout)
