"""Running learned skills open loop: a goal's skill chain, sampled, checked kinematically, rolled
out once in the twin.

A goal ``verb(OBJECT, TARGET)`` is done by the chain ``pick[OBJECT]`` then
``place[OBJECT,TARGET]`` (the skill keys of :class:`caster_core.demos.SkillSegment`). For each
skill in turn:

1. the entities' points: the first picture of every scene camera, segmented by a Segmenter
   with the task's descriptions (an entity an earlier skill moved: its points moved by that
   skill's predicted effect);
2. the anchor frame ``A``: the anchor's twin pose (moved by the predicted effects as well);
3. ``samples`` action sequences from the sampler; the first that passes the kinematic check is
   taken: the straight Cartesian path through its TCP waypoints (cut into steps of at most
   1 cm and 0.05 rad, as the demonstrations' scripts move) has an IK solution at every step,
   solved in turn from where the previous skill ended, within the joint limits, and the
   joint-linear motion between steps keeps the TCP within 5 mm of the straight line (a jump
   to another IK branch does not). No twin rollout picks it;
4. the effect model's prediction moves the entities for the next skill.

The taken waypoints are spread over each skill's mean demonstrated duration (``duration / H``
apart, the steps between them evenly, slower where a joint would pass its velocity limit),
joint targets interpolated linearly between the steps on the task clock from the robot's home,
the gripper likewise; the whole chain is rolled out once in the twin and judged by the task's
success predicate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    IDENTITY_POSE,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_angle,
    quat_from_rotvec,
    quat_to_matrix,
    rotvec_from_quat,
)
from caster_core.kinematics import RobotKinematics
from caster_core.planning import SkillCall, parse_goal
from caster_core.predicates import evaluate_rollout
from caster_core.skills import SkillExample, pose_from_9d, poses_from_actions
from caster_core.specs import TaskSpec

F = NDArray[np.float64]


def skill_chain(goal: str) -> tuple[SkillCall, ...]:
    """``verb(OBJECT, TARGET)`` -> ``pick[OBJECT]``, ``place[OBJECT,TARGET]``."""
    atoms = parse_goal(goal)
    if len(atoms) != 1 or atoms[0].target is None:
        raise BadInputError(f"goal {goal!r} is not one VERB(OBJECT, TARGET) with a target", "e.g. hang(mug_short, peg_low_1)")
    atom = atoms[0]
    return SkillCall("pick", (atom.object,)), SkillCall("place", (atom.object, atom.target))


def cartesian_path(X_WT_from: F, X_WT: F, max_step_m: float = 0.01, max_step_rad: float = 0.05) -> tuple[F, F]:
    """The straight TCP path through waypoints ``X_WT`` ``(H, 4, 4)`` from ``X_WT_from``
    ``(4, 4)``: positions linear, rotations along the geodesic, each segment cut into equal
    steps of at most ``max_step_m`` and ``max_step_rad``. Returns the poses ``(N, 4, 4)``
    (ending exactly on every waypoint) and where each lies, ``(N,)`` in waypoint units (``k``
    is waypoint ``k``, ``-1`` the start, ``k - 0.5`` halfway to ``k``)."""
    poses, along = [], []
    previous = np.asarray(X_WT_from, float)
    for k, target in enumerate(np.asarray(X_WT, float)):
        turn = rotvec_from_quat(matrix_to_quat(previous[:3, :3].T @ target[:3, :3]))
        shift = target[:3, 3] - previous[:3, 3]
        steps = max(1, int(np.ceil(max(np.linalg.norm(shift) / max_step_m, np.linalg.norm(turn) / max_step_rad))))
        for fraction in np.arange(1, steps + 1) / steps:
            X = np.eye(4)
            X[:3, :3] = previous[:3, :3] @ quat_to_matrix(quat_from_rotvec(fraction * turn))
            X[:3, 3] = previous[:3, 3] + fraction * shift
            poses.append(X)
            along.append(k - 1 + fraction)
        poses[-1] = target
        previous = target
    return np.stack(poses), np.asarray(along)


JOINT_MOVE_RAD = (1.2, 0.15)
"""When the TCP turns between consecutive waypoints by more than the first (rad), the stretch
around it where every step turns by more than the second is a move in joint space: the
straight Cartesian motions of the demonstrations turn the hand by at most 0.77 rad between rows
(the mug tree's carry, 32 rows per skill), the cabinet's scripted wrist turn into a level
grasp by 1.4-1.5 rad in its learned samples; the waypoints inside the stretch are samples of
that move, not Cartesian targets."""


def _joint_moves(turns: F, fast_rad: float, slow_rad: float) -> list[tuple[int, int]]:
    """``(a, b)`` stretches of points ``a`` to ``b`` (``turns[i]`` from point ``i`` to ``i + 1``)
    to go through in joint space, in order, not overlapping."""
    moves: list[tuple[int, int]] = []
    for i in np.flatnonzero(turns > fast_rad):
        if moves and i < moves[-1][1]:
            continue
        a, b = int(i), int(i) + 1
        while a > 0 and turns[a - 1] > slow_rad:
            a -= 1
        while b < len(turns) and turns[b] > slow_rad:
            b += 1
        a = max(a, moves[-1][1] if moves else 0)
        moves.append((a, b))
    return moves


def ik_path(kinematics: RobotKinematics, X_WB: F, X_WT: F, q_start: F, path_tolerance_m: float = 0.005,
            joint_move_rad: tuple[float, float] = JOINT_MOVE_RAD) -> tuple[F, F, bool]:
    """Joint path for TCP waypoints ``X_WT`` ``(H, 4, 4)`` in ``W``, reached from ``q_start``
    along :func:`cartesian_path` (as the demonstrations' scripts move: straight in Cartesian
    space), solved in turn; a stretch that turns as only a joint-space move does
    (:data:`JOINT_MOVE_RAD`) is one: its last waypoint solved, with restarts, from where the arm
    is, the joints linear in between (at most 0.05 rad per step), the waypoints inside it
    passed by. Returns the joint positions ``(N, J)``, where each lies in waypoint units
    ``(N,)``, and whether the path passes: every pose solved within the joint limits, and along
    the Cartesian runs the joint-linear motion between consecutive poses keeping the TCP within
    ``path_tolerance_m`` of the straight line between them at its midpoint (a jump to another
    IK branch sweeps the hand away)."""
    X_WT = np.asarray(X_WT, float)
    X_BW = np.linalg.inv(X_WB)
    q_here = np.asarray(q_start, float)
    points = np.concatenate([(X_WB @ pose_to_matrix(kinematics.tcp_pose(q_here)))[None], X_WT])  # the start, then each waypoint
    turns = np.array([quat_angle(matrix_to_quat(points[i, :3, :3]), matrix_to_quat(points[i + 1, :3, :3])) for i in range(len(X_WT))])
    qs, alongs, ok, at = [], [], True, 0  # at: the point the arm is at
    for a, b in [*_joint_moves(turns, *joint_move_rad), (len(X_WT), len(X_WT))]:
        if a > at:  # the Cartesian run through points at + 1 .. a
            X_dense, along = cartesian_path(points[at], X_WT[at:a])
            result = kinematics.solve_ik(np.stack([matrix_to_pose(X_BW @ x) for x in X_dense]), q_here, restarts=0)
            q = np.asarray(result.q)
            path = np.concatenate([q_here[None], q])
            reached = kinematics.tcp_pose(path)[:, :3]
            halfway = kinematics.tcp_pose(0.5 * (path[:-1] + path[1:]))[:, :3]
            deviation = np.linalg.norm(halfway - 0.5 * (reached[:-1] + reached[1:]), axis=1)
            ok = ok and bool(np.all(result.success)) and bool(np.all(deviation <= path_tolerance_m))
            qs.append(q)
            alongs.append(along + at)
            q_here = q[-1]
        if b > a:  # the joint-space move from point a to point b
            result = kinematics.solve_ik(matrix_to_pose(X_BW @ X_WT[b - 1])[None], q_here, restarts=8)
            q_to = np.asarray(result.q)[0]
            steps = max(1, int(np.ceil(np.abs(q_to - q_here).max() / 0.05)))
            fraction = np.arange(1, steps + 1) / steps
            qs.append(q_here + fraction[:, None] * (q_to - q_here))
            alongs.append(a - 1 + fraction * (b - a))
            ok = ok and bool(np.all(result.success))
            q_here = q_to
        at = b
    return np.concatenate(qs), np.concatenate(alongs), ok


def retimed(q_path: F, along: F, q_from: F, spacing_s: float, velocity_limits: F) -> F:
    """``(N,)`` times (s, from the piece's start) of joint path ``q_path`` ``(N, J)`` reached
    in turn from ``q_from``, its points lying at ``along`` in waypoint units (:func:`ik_path`):
    waypoints ``spacing_s`` apart, points in between spread evenly, slower where a joint would
    pass its velocity limit."""
    nominal = spacing_s * np.diff(np.concatenate([[-1.0], along]))
    steps = np.abs(np.diff(np.concatenate([np.asarray(q_from, float)[None], q_path]), axis=0))
    return np.cumsum(np.maximum(nominal, (steps / velocity_limits).max(axis=1)))


STILL_EFFECT = (0.005, 0.05)
"""Largest effect (m of translation, rad of rotation in the anchor frame) that counts as not
moving an entity (:func:`skill_table`)."""

START_AGREEMENT = (0.01, 0.05)
"""How close (m, rad) every example's start TCP must lie to their mean for a skill to have a
demonstrated start (``start_W`` of :func:`skill_table`)."""


def skill_table(examples: Sequence[SkillExample]) -> dict[str, dict[str, Any]]:
    """Per skill key what execution needs of its examples: their count, the entities, the
    mean demonstrated duration (s) and ``start_W``, the TCP pose ``(7,)`` in ``W`` every
    example started from (within :data:`START_AGREEMENT` of their mean; ``None`` where the
    starts differ, as a place starts wherever its pick ended), and ``moved``, per entity the
    share of examples whose effect moved it by more than :data:`STILL_EFFECT` (a pick that ends
    as the fingers close moves its mug in none or few); the ``skills`` entry of ``skills.json``."""
    table: dict[str, dict[str, Any]] = {}
    durations: dict[str, list[float]] = {}
    starts: dict[str, list[F]] = {}
    moved: dict[str, list[np.ndarray]] = {}
    for example in examples:
        entry = table.setdefault(example.skill, {"examples": 0, "entities": list(example.entities)})
        entry["examples"] += 1
        durations.setdefault(example.skill, []).append(example.duration_s)
        X_AT, _ = poses_from_actions(example.start[None])
        starts.setdefault(example.skill, []).append(pose_to_matrix(example.X_WA) @ pose_to_matrix(X_AT[0]))
        motions = [pose_to_matrix(pose_from_9d(row)) for row in example.effects]
        here = np.array([np.linalg.norm(M[:3, 3]) > STILL_EFFECT[0] or quat_angle(matrix_to_quat(M[:3, :3]), IDENTITY_POSE[3:]) > STILL_EFFECT[1]
                         for M in motions])
        moved.setdefault(example.skill, []).append(here)
    for key, entry in table.items():
        entry["mean_duration_s"] = float(np.mean(durations[key]))
        entry["start_W"] = _common_pose(starts[key])
        entry["moved"] = [round(float(m), 3) for m in np.mean(moved[key], axis=0)]
    return table


def _common_pose(poses: Sequence[F]) -> list[float] | None:
    """The mean of ``poses`` ``(4, 4)`` as ``(7,)`` when all lie within :data:`START_AGREEMENT`
    of it, else None."""
    X = np.stack(poses)
    mean_p = X[:, :3, 3].mean(axis=0)
    u, _, vt = np.linalg.svd(X[:, :3, :3].sum(axis=0))
    mean_R = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    far = np.linalg.norm(X[:, :3, 3] - mean_p, axis=1).max()
    turned = max(quat_angle(matrix_to_quat(mean_R), matrix_to_quat(x[:3, :3])) for x in X)
    if far > START_AGREEMENT[0] or turned > START_AGREEMENT[1]:
        return None
    mean = np.eye(4)
    mean[:3, :3], mean[:3, 3] = mean_R, mean_p
    return [float(v) for v in matrix_to_pose(mean)]


def run_goal(task: TaskSpec, goal: str, twin: Any, segmenter: Any, sampler: Any, effects: Any, record: Mapping[str, Any], *,
             samples: int = 32, seed: int = 0, video: Path | None = None) -> dict[str, Any]:
    """Run ``goal``'s skill chain in ``task``'s twin (module docstring) with the steps of
    :mod:`caster_core.skill_planning`, then :func:`execute_plan`; returns ``success``,
    ``reason``, per skill the sample taken and the effect model's error against the twin
    (``effect_errors``: entity, cm at its origin, deg)."""
    # skill_planning builds on this module's paths and timing: imported here, not at the top
    from caster_core.skill_planning import PlannedSkill, SkillLibrary, SkillScene, after_effect, follow, skill_query, timed

    scene = SkillScene.of_task(task, twin, segmenter, seed=seed)
    library = SkillLibrary.on(task.scene, sampler, effects, record["skills"])
    kinematics = RobotKinematics.load(scene.robot)
    state = scene.start()
    steps: list[PlannedSkill] = []
    taken: list[dict[str, Any]] = []
    for call in skill_chain(goal):
        if call not in library.grounding:
            return {"success": False, "reason": f"no learned skill {call.key} (learned: {sorted(record['skills'])})", "skills": taken}
        query, X_WA = skill_query(scene, library, state, call)
        chosen = None
        for index, actions in enumerate(sampler.sample(query, samples, seed)):
            candidate = follow(kinematics, scene.X_WB, X_WA, actions, state.q, state.grip)
            if candidate.ok:
                chosen = (index, candidate)
                break
        if chosen is None:
            return {"success": False, "reason": f"{call.key}: none of {samples} samples passes the kinematic check", "skills": taken}
        index, candidate = chosen
        after = after_effect(scene, state, call, effects.predict(query, 1, seed)[0], X_WA, candidate)
        moved = {e: after.poses_W[e] for e in call.entities if e not in scene.fixed}
        steps.append(PlannedSkill(call, library.grounding[call], index, None, candidate.q,
                                  timed(candidate, state.q, float(library.entry(call)["mean_duration_s"]), kinematics),
                                  candidate.grip, moved))
        taken.append({"skill": call.key, "sample": index})
        state = after
    executed = execute_plan(task, steps, twin, video=video)
    return {"success": executed["success"], "reason": executed["reason"], "skills": taken, "effect_errors": executed["effect_errors"]}


def goal_parts(task: TaskSpec) -> tuple[Any, ...]:
    """The parts of ``task``'s success that name a goal object (``targets``): the children of
    a top-level ``all`` that do (one ``hung`` per mug), else the whole predicate."""
    success = task.success
    if success is None:
        return ()
    children = getattr(success, "of", None) if getattr(success, "type", "") == "all" else None
    if not children:
        return (success,)
    targets = set(task.targets)
    parts = tuple(child for child in children if targets & set(child.needed_objects(task)))
    return parts or (success,)


def execute_plan(task: TaskSpec, steps: Sequence[Any], twin: Any, *, video: Path | None = None) -> dict[str, Any]:
    """Roll ``steps`` (:class:`caster_core.skill_planning.PlannedSkill`) out once in ``task``'s
    twin from the robot's home, each transit then its skill on the task clock; returns
    ``success`` and ``reason`` (the task's predicate), ``partial`` (the share of
    :func:`goal_parts` that hold), ``parts`` (each part's label and verdict), ``duration_s``
    (the plan's length) and the predicted effects' error against the twin (``effect_errors``)."""
    scene = task.scene
    twin.load(scene)
    kinematics = RobotKinematics.load(scene.robot.name)
    pieces, owner = [], []
    for k, step in enumerate(steps):
        if step.transit is not None:
            pieces.append((step.transit.times_s[1:], step.transit.q[1:], np.zeros(len(step.transit.q) - 1)))
            owner.append(None)
        pieces.append((step.times_s, step.q, step.grip))
        owner.append(k)
    q, g, ends = on_clock(pieces, task.clock.fps, task.clock.num_frames, np.asarray(kinematics.home, float), 0.0)
    duration = float(sum(piece[0][-1] for piece in pieces))
    rollout = twin.rollout(q[None], g[None], task.clock.fps)
    report = evaluate_rollout(task.success, task, rollout)
    parts = [(part.label(), bool(evaluate_rollout(part, task, rollout).passed[0])) for part in goal_parts(task)]
    errors = effect_errors([(steps[k], ends[piece]) for piece, k in enumerate(owner) if k is not None], rollout)
    if video is not None:
        twin.save_rollout_video(video, q, g, task.clock.fps, scene.cameras[0].name)
    clock_s = (task.clock.num_frames - 1) / task.clock.fps
    reason = report.explain(0)
    if duration > clock_s:
        reason = f"the plan takes {duration:.1f} s, longer than the task clock's {clock_s:.1f} s; {reason}"
    return {"success": bool(report.passed[0]), "reason": reason, "partial": float(np.mean([ok for _, ok in parts])) if parts else float(report.passed[0]),
            "parts": [{"part": label, "holds": ok} for label, ok in parts], "duration_s": round(duration, 3), "effect_errors": errors}


def effect_errors(ran: Sequence[tuple[Any, int]], rollout: Any) -> list[dict[str, Any]]:
    """Each step's predicted effects (:class:`~caster_core.skill_planning.PlannedSkill`
    ``predicted``) against the twin's poses at the step's last frame of ``rollout``: per moved
    entity the skill, the entity and the error in cm and degrees. ``ran``: (step, frame) pairs."""
    errors = []
    for step, frame in ran:
        for entity, X_pred in step.predicted.items():
            X_true = pose_to_matrix(rollout.object_poses[0, frame, rollout.object_names.index(entity)])
            errors.append({"skill": step.call.key, "entity": entity, "cm": 100.0 * float(np.linalg.norm(X_true[:3, 3] - X_pred[:3, 3])),
                           "deg": float(np.degrees(quat_angle(matrix_to_quat(X_true[:3, :3]), matrix_to_quat(X_pred[:3, :3]))))})
    return errors


def on_clock(pieces: Sequence[tuple[F, F, F]], fps: float, num_frames: int, q_start: F, grip_start: float) -> tuple[F, F, list[int]]:
    """Joint targets ``(T, J)`` and gripper targets ``(T,)`` on a clock of ``num_frames``
    frames at ``fps``, from ``q_start`` at time 0 through each piece's waypoints at its times
    (``(times (H,), q (H, J), grip (H,))``, from the piece's start; a piece may be empty),
    linear in between, the last held; and each piece's last frame."""
    T = int(num_frames)
    times, qs, gs, ends = [np.zeros(1)], [np.asarray(q_start, float)[None]], [np.array([grip_start])], []
    t0 = 0.0
    for at, q_path, grip in pieces:
        if len(at):
            times.append(t0 + at)
            qs.append(q_path)
            gs.append(grip)
            t0 += float(at[-1])
        ends.append(min(T - 1, int(round(t0 * fps))))
    t = np.concatenate(times)
    q_way, g_way = np.concatenate(qs), np.concatenate(gs)
    clock = np.arange(T) / fps
    q = np.stack([np.interp(clock, t, q_way[:, j]) for j in range(q_way.shape[1])], axis=1)
    g = np.interp(clock, t, g_way)
    return q, np.clip(g, 0.0, 1.0), ends
