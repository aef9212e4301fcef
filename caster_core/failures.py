"""Why an executed trajectory failed, by the stage it failed at.

:func:`classify_execution` reads one rollout row of a task's execution and names the first
stage that went wrong, in the order a manipulation happens:

| category | meaning |
|---|---|
| ``success`` | the task's success predicate holds |
| ``unstable`` | the physics diverged |
| ``unreachable`` | the arm could not follow the path (IK error beyond tolerance) |
| ``grasp_missed`` | a target was never grasped and lifted (or, pushed, never moved) |
| ``dropped`` | a target was lifted but slipped or fell out of the hand before it was let go |
| ``placed_wrong`` | the targets were carried, but the goal does not hold (placed, poured, turned or drawn wrong) |
| ``irrelevant_force`` | only the side conditions fail: too much force on an object that must not be disturbed, or something knocked off the table |

A target is *held* in a closed window of the gripper (command >= 0.99) that starts with the
TCP within :data:`NEAR_M` of it; it is *lifted* when it rises :data:`LIFT_M` above where it was
when the window started, and *dropped* when, after lifting, its position in the TCP frame
moves more than :data:`SLIP_M` before the gripper opens. Targets on a hinge and particles are
judged by whether they moved at all. Units SI; poses ``(..., 7)`` in W.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.geometry import compose_poses, invert_pose
from caster_core.predicates import evaluate_rollout
from caster_core.specs import TaskSpec
from caster_core.types import RolloutBatch

__all__ = ["CATEGORIES", "LIFT_M", "NEAR_M", "SLIP_M", "classify_execution", "count_categories", "target_stage"]

F = NDArray[np.float64]

CATEGORIES: tuple[str, ...] = ("success", "unstable", "unreachable", "grasp_missed", "dropped", "placed_wrong",
                               "irrelevant_force")
"""The categories, in the order a manipulation happens (the first that applies is reported)."""

SIDE_CONDITIONS = ("max_force", "nothing_off_table")
"""Predicate types that guard the rest of the scene rather than state the goal."""

NEAR_M = 0.08
"""A closed window of the gripper holds a target when the TCP is this close to its origin (m)
when the window starts."""

LIFT_M = 0.01
"""A held target counts as lifted once it rises this far (m)."""

SLIP_M = 0.02
"""A lifted target counts as dropped when it moves this far (m) in the TCP frame before the
gripper opens."""

MOVED_M = 0.01
"""A pushed target (or any target not grasped) counts as moved once its origin moved this far (m)."""

CLOSED = 0.99


def _windows(closed: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``(first, last)`` frame of each run of True in ``closed`` ``(T,)``."""
    edges = np.diff(np.concatenate([[0], closed.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _leaves(predicate: Any) -> Iterable[Any]:
    children = list(predicate.children())
    if not children or getattr(predicate, "type", None) == "not":
        yield predicate
        return
    for _, child in children:
        yield from _leaves(child)


def target_stage(task: TaskSpec, name: str, poses: F, tcp: F, gripper: ArrayLike) -> str | None:
    """``grasp_missed`` or ``dropped`` for the target ``name`` with poses ``(T, 7)``, the TCP's
    ``tcp`` ``(T, 7)`` and the gripper commands ``(T,)``, or None when it was held and carried
    (or, on a hinge, moved)."""
    closed = np.asarray(gripper, dtype=np.float64) >= CLOSED
    obj = task.scene.object(name)
    if obj.attached is not None:
        moved = float(np.max(np.linalg.norm(poses[:, :3] - poses[:1, :3], axis=1)))
        return None if moved >= MOVED_M else "grasp_missed"
    for first, last in _windows(closed):
        if float(np.linalg.norm(tcp[first, :3] - poses[first, :3])) > NEAR_M:
            continue
        rise = poses[first:last + 1, 2] - poses[first, 2]
        lifted = np.flatnonzero(rise >= LIFT_M)
        if lifted.size == 0:
            continue
        start = first + int(lifted[0])
        X_TO = compose_poses(invert_pose(tcp[start:last + 1]), poses[start:last + 1])
        slip = np.linalg.norm(X_TO[:, :3] - X_TO[:1, :3], axis=1)
        return "dropped" if float(slip.max()) > SLIP_M else None
    return "grasp_missed"


def classify_execution(
    task: TaskSpec,
    rollout: RolloutBatch,
    gripper: ArrayLike,
    *,
    row: int = 0,
    ik_error_m: float = 0.0,
    ik_error_rad: float = 0.0,
    ik_tolerance_m: float = 0.005,
    ik_tolerance_rad: float = 0.05,
) -> str:
    """The category (:data:`CATEGORIES`) of row ``row`` of ``rollout``, executed with the
    gripper commands ``gripper`` ``(T,)`` (or ``(B, T)``) and the worst IK errors of its path
    (m, rad): ``unstable``, else ``success`` when the task's predicate holds (so the category
    agrees with the execution's success), else ``unreachable`` when the IK was off by more than
    the tolerances, else the stage at which a target failed. A task without a predicate is
    ``success`` unless the rollout is unstable or unreachable."""
    if bool(rollout.unstable[row]):
        return "unstable"
    predicate = task.success
    if predicate is None:
        return "unreachable" if ik_error_m > ik_tolerance_m or ik_error_rad > ik_tolerance_rad else "success"
    sub = RolloutBatch(
        object_names=rollout.object_names, object_poses=rollout.object_poses[row:row + 1],
        ee_poses=rollout.ee_poses[row:row + 1], joint_positions=rollout.joint_positions[row:row + 1],
        peak_contact_force_n=rollout.peak_contact_force_n[row:row + 1],
        joint_limit_margin=rollout.joint_limit_margin[row:row + 1], unstable=rollout.unstable[row:row + 1],
    )
    if bool(evaluate_rollout(predicate, task, sub).passed[0]):
        return "success"  # what the world shows decides, however far the IK was off
    if ik_error_m > ik_tolerance_m or ik_error_rad > ik_tolerance_rad:
        return "unreachable"
    g = np.asarray(gripper, dtype=np.float64)
    g = g[row] if g.ndim == 2 else g
    names = rollout.object_names
    for name in task.handled_objects:
        if name not in names:
            continue
        stage = target_stage(task, name, sub.object_poses[0, :, names.index(name)], sub.ee_poses[0], g)
        if stage is not None:
            return stage
    goal_failed = any(
        not bool(evaluate_rollout(leaf, task, sub).passed[0])
        for leaf in _leaves(predicate) if getattr(leaf, "type", None) not in SIDE_CONDITIONS
    )
    return "placed_wrong" if goal_failed else "irrelevant_force"


def count_categories(categories: Iterable[str], runs_without_trajectory: int = 0) -> dict[str, int]:
    """Counts per category of :data:`CATEGORIES` (every one present, 0 when none), plus
    ``no_trajectory`` for runs that produced no trajectory to execute."""
    counts: Mapping[str, int] = Counter(categories)
    unknown = set(counts) - set(CATEGORIES)
    if unknown:
        raise ValueError(f"unknown failure categories {sorted(unknown)}; known: {list(CATEGORIES)}")
    return {**{c: int(counts.get(c, 0)) for c in CATEGORIES}, "no_trajectory": int(runs_without_trajectory)}
