"""Executing a plan with replanning: plan, run the plan's first skills up to the next time the
hand is empty, look again, plan what is left, until the goal holds or the clock runs out.

Where :func:`caster_core.skill_execution.execute_plan` rolls a whole plan out open loop (the
plan made from the first pictures, every later skill sampled against predicted effects),
:func:`run_replanning` closes the loop at the skill level. Each round:

1. the twin, in the state the previous rounds left it in, is pictured and segmented again
   (:meth:`SkillScene.in_twin <caster_core.skill_planning.SkillScene.in_twin>`: the entities'
   points where they are now, the arm at its current joints);
2. the goal's atoms that the skills run so far achieve (by their calls, as the planner counts
   them: a place on a peg hangs that mug) are dropped. The planner is not told whether they
   held in the twin: it has no more of an oracle than the open-loop plan has, and the task
   clock leaves no time to do a skill twice;
3. the Planner plans the remaining atoms from there (seed ``seed + round``), and the plan's
   steps up to and including the first that lets go (:func:`until_hand_empty`: a pick and its
   place) run in the twin (Simulator capability ``closed_loop``: ``advance`` keeps the state),
   each transit then its skill, on the task clock.

With ``every="skill"`` a round runs one skill, and the next round plans only the rest of the
last plan's skeleton (:class:`RestOfPlan`) from what the twin shows: a place is sampled
against the mug where the pick left it, not where the pick's predicted effect put it. Where the
rest cannot be planned again from there, its steps run as they were planned.

What replanning changes is what later skills are sampled against: the entities where the twin
shows them (a hung mug where it hangs, a knocked one where it lies), not where effects predicted
from the first pictures put them. It stops when every atom is done, when a round finds nothing
to run, when the clock is spent or after ``max_rounds``; the last command is held to the
clock's end and the joined frames are judged as one rollout, as :func:`execute_plan` judges its
own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.errors import BadInputError
from caster_core.geometry import pose_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.planning import PlanningProblem, ReplanMode, Skeleton, SymbolicDomain, achieves, starts_with
from caster_core.predicates import evaluate_rollout
from caster_core.rollouts import join_pieces
from caster_core.scene import initial_poses
from caster_core.skill_execution import effect_errors, goal_parts, on_clock
from caster_core.skill_planning import REJECTED, Plan, PlannedSkill, SkillLibrary, SkillScene
from caster_core.specs import TaskSpec
from caster_core.stack import write_plan
from caster_core.types import RolloutBatch

__all__ = ["RestOfPlan", "run_replanning", "until_hand_empty"]


def until_hand_empty(steps: Sequence[PlannedSkill]) -> tuple[PlannedSkill, ...]:
    """The first steps of a plan up to and including the first one that lets go: its gripper
    closed (command 0.5 or more) at some point and open at its end (all of them where none
    does). A pick that ends as the fingers start to close does not; its place does."""
    for k, step in enumerate(steps):
        grip = np.asarray(step.grip, float)
        if float(grip.max(initial=0.0)) >= 0.5 and float(grip[-1]) < 0.5:
            return tuple(steps[:k + 1])
    return tuple(steps)


@dataclass(frozen=True)
class RestOfPlan:
    """A SkeletonProposer of one skeleton, ``calls``: what is left of the plan a round ran the
    first skill of (none where that skeleton starts with a failed prefix)."""

    calls: Skeleton

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        if any(starts_with(self.calls, prefix) for prefix in failed_prefixes):
            return ()
        return (tuple(self.calls),)


def run_replanning(task: TaskSpec, goal: str, *, twin: Any, segmenter: Any, library: SkillLibrary, planner: Any, proposer: Any,
                   transit: Any, seed: int, out: Path, video: bool = False,
                   symbols: Callable[[TaskSpec, Mapping[str, Any]], SymbolicDomain] | None = None,
                   every: ReplanMode = "hand_empty", max_rounds: int | None = None) -> dict[str, Any]:
    """Plan ``goal`` in ``task``'s twin and run it with replanning (module docstring), a round
    ``every`` time the hand is empty or after every skill. Writes
    each round's plan and tree picture to ``out/rounds/round_R/`` (the first round's also as
    ``out/plan.json`` and ``out/tree.png``) and returns the trial's result fields: those of
    :func:`~caster_core.skill_execution.execute_plan`, the planning figures summed over the
    rounds, and ``rounds`` (per round: the goal planned, whether a plan was found, the calls
    run, the planning seconds)."""
    if not (callable(getattr(twin, "advance", None)) and callable(getattr(twin, "snapshot", None))):
        raise BadInputError(f"the simulator {type(twin).__name__} cannot advance itself (capability closed_loop)",
                            "replan in a simulator with closed_loop, such as mujoco, or run the plan open loop")
    scene_spec = task.scene
    atoms = PlanningProblem(goal, library.calls, task.object_descriptions()).atoms
    parts = goal_parts(task)
    kinematics = RobotKinematics.load(scene_spec.robot.name)
    twin.load(scene_spec)
    start_state = twin.snapshot()
    fps, T = float(task.clock.fps), int(task.clock.num_frames)
    q_command, grip_command = np.asarray(kinematics.home, float), 0.0
    q_now, poses = q_command.copy(), initial_poses(scene_spec)
    pieces: list[RolloutBatch] = []
    frame = 0  # the frames advanced so far
    joints: list[np.ndarray] = []
    grips: list[np.ndarray] = []
    ran: list[tuple[PlannedSkill, int]] = []  # each step run and its last frame
    rest: tuple[PlannedSkill, ...] = ()  # with every="skill": what the last plan has still to run
    rounds: list[dict[str, Any]] = []
    first: Plan | None = None
    stop = ""
    for r in range(max_rounds if max_rounds is not None else (6 if every == "skill" else 2) * len(atoms) + 2):
        remaining = [atom for atom in atoms if not any(achieves(step.call, atom) for step, _ in ran)]
        if not remaining:
            break
        if frame >= T:
            stop = "the clock ran out"
            break
        started = time.perf_counter()
        scene = SkillScene.in_twin(task, twin, segmenter, q_now, poses, grip=grip_command, seed=seed + r)
        goal_r = " & ".join(str(a) for a in remaining)
        problem = PlanningProblem(goal_r, library.calls, task.object_descriptions(), symbols(task, scene.poses_W) if symbols else None)
        plan = planner.plan(problem, scene, library, RestOfPlan(tuple(s.call for s in rest)) if rest else proposer, transit, seed + r)
        plan_s = time.perf_counter() - started
        if first is None:
            first = plan
        write_plan(out / "rounds" / f"round_{r}", goal_r, problem, plan, f"{task.name}, round {r}: {goal_r}")
        if r == 0:
            write_plan(out, goal_r, problem, plan, f"{task.name}: {goal_r}")
        # what is left of the last plan runs as planned where it cannot be planned again from here
        steps = plan.steps or rest or plan.partial
        unit = tuple(steps[:1]) if every == "skill" else until_hand_empty(steps)
        rounds.append({"round": r, "goal": goal_r, "found": plan.found, "reason": plan.reason, "plan_s": round(plan_s, 2),
                       "skeletons_tried": len(plan.skeletons), "nodes": len(plan.tree),
                       "rejected": plan.rejections(), "ran": [step.call.key for step in unit], "as_planned_before": bool(rest) and not plan.found})
        rest = tuple(steps[len(unit):]) if every == "skill" else ()
        if not unit:
            stop = f"round {r} found nothing to run ({plan.reason})"
            break
        q, g, ends = on_clock(_step_pieces(unit), fps, T - frame + 1, q_command, grip_command)
        q, g = q[1:], g[1:]  # frame 0 is the last command, already sent
        q, g = q[:ends[-1]], g[:ends[-1]]
        if not len(q):
            stop = "the clock ran out"
            break
        piece = twin.advance(q, g, fps)
        if bool(piece.unstable[0]):
            stop = f"the twin diverged in round {r}"
            break
        for k, step in enumerate(unit):
            ran.append((step, frame + min(ends[2 * k + 1], len(q)) - 1))
        pieces.append(piece)
        joints.append(q)
        grips.append(g)
        frame += len(q)
        q_command, grip_command = q[-1], float(g[-1])
        q_now = np.asarray(piece.joint_positions[0, -1], float)[:kinematics.num_joints]
        poses = {**poses, **{name: pose_to_matrix(piece.object_poses[0, -1, i]) for i, name in enumerate(piece.object_names)}}
    active = frame
    if frame < T:
        hold_q, hold_g = np.repeat(q_command[None], T - frame, axis=0), np.full(T - frame, grip_command)
        piece = twin.advance(hold_q, hold_g, fps)
        if not bool(piece.unstable[0]):
            pieces.append(piece)
            joints.append(hold_q)
            grips.append(hold_g)
    result = _summary(first, rounds)
    rollout = join_pieces(pieces) if pieces else None
    if rollout is None or bool(rollout.unstable[0]):
        result.update({"success": False, "reason": stop or "nothing ran", "partial": 0.0, "parts": [], "duration_s": 0.0,
                       "effect_errors": []})
        return result
    report = evaluate_rollout(task.success, task, rollout)
    verdicts = [(part.label(), bool(evaluate_rollout(part, task, rollout).passed[0])) for part in parts]
    reason = report.explain(0)
    result.update({"success": bool(report.passed[0]), "reason": reason if report.passed[0] or not stop else f"{stop}; {reason}",
                   "partial": float(np.mean([ok for _, ok in verdicts])) if verdicts else float(report.passed[0]),
                   "parts": [{"part": label, "holds": ok, **({"atom": str(atoms[k])} if len(verdicts) == len(atoms) else {})}
                             for k, (label, ok) in enumerate(verdicts)],
                   "duration_s": round(active / fps, 3),
                   "effect_errors": effect_errors(ran, rollout)})
    if video and callable(getattr(twin, "save_rollout_video", None)):
        twin.restore(start_state)
        twin.save_rollout_video(out / "rollout.mp4", np.concatenate(joints), np.concatenate(grips), fps, scene_spec.cameras[0].name)
    return result


def _step_pieces(steps: Sequence[PlannedSkill]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per step its transit (an empty piece where it has none, so that step ``k``'s skill is
    piece ``2k + 1``) then its skill, as :func:`on_clock` takes them."""
    pieces = []
    for step in steps:
        if step.transit is not None:
            pieces.append((step.transit.times_s[1:], step.transit.q[1:], np.zeros(len(step.transit.q) - 1)))
        else:
            pieces.append((np.zeros(0), np.zeros((0, step.q.shape[1])), np.zeros(0)))
        pieces.append((step.times_s, step.q, step.grip))
    return pieces


def _summary(first: Plan | None, rounds: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The planning figures of a trial: the first round's plan (found, reason), the rest summed."""
    return {"found": bool(first and first.found), "plan_reason": first.reason if first else "no round planned",
            "plan_s": round(sum(r["plan_s"] for r in rounds), 2), "skeletons_tried": sum(r["skeletons_tried"] for r in rounds),
            "nodes": sum(r["nodes"] for r in rounds),
            "rejected": {s: sum(r["rejected"][s] for r in rounds) for s in REJECTED},
            "backtracked": any(r["skeletons_tried"] > 1 or any(r["rejected"].values()) for r in rounds),
            "replanned": True, "rounds": list(rounds)}
