"""Learned skills: the training examples a skill sampler and an effect model learn from, and the
action and effect layouts they exchange.

Every quantity of a skill is expressed in its *anchor frame* ``A``: the pose, at the skill's
start, of the segment's anchor entity (``SkillSegment.anchor``). A skill learned on a mug at
one place therefore applies to a mug anywhere.

Layouts (``H`` actions per skill, ``N`` points, ``E`` entities):

- an *action* row is 10 numbers: TCP position in ``A`` (m), the first two columns of its
  rotation matrix ``R_AT`` (the continuous "6D" rotation, columns stacked: ``R[:, 0]`` then
  ``R[:, 1]``), and the gripper command in [0, 1] (0 open, 1 closed);
- an *effect* row is 9 numbers per entity: the translation (m) and 6D rotation of the
  entity's rigid motion over the skill, ``X_A0A1`` with the entity's points at the end
  ``p_A1 = X_A0A1 p_A0`` (both in ``A``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.geometry import matrix_to_quat, quat_to_matrix
from caster_core.types import _frozen, _require

F = NDArray[np.float64]

ACTION_SIZE = 10
"""xyz (3) + 6D rotation (6) + gripper (1)."""

EFFECT_SIZE = 9
"""xyz (3) + 6D rotation (6)."""


def rotation_to_6d(R: ArrayLike) -> F:
    """``(..., 6)`` the first two columns of rotation matrices ``(..., 3, 3)``."""
    R = np.asarray(R, dtype=np.float64)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rotation_from_6d(six: ArrayLike) -> F:
    """Rotation matrices ``(..., 3, 3)`` from ``(..., 6)`` by Gram-Schmidt (any two
    non-parallel vectors give a valid rotation)."""
    six = np.asarray(six, dtype=np.float64)
    a, b = six[..., :3], six[..., 3:6]
    x = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b - np.sum(x * b, axis=-1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def pose_to_9d(pose: ArrayLike) -> F:
    """``(..., 9)`` xyz + 6D rotation of poses ``(..., 7)``."""
    pose = np.asarray(pose, dtype=np.float64)
    return np.concatenate([pose[..., :3], rotation_to_6d(quat_to_matrix(pose[..., 3:7]))], axis=-1)


def pose_from_9d(row: ArrayLike) -> F:
    """Poses ``(..., 7)`` from ``(..., 9)`` rows."""
    row = np.asarray(row, dtype=np.float64)
    R = rotation_from_6d(row[..., 3:9])
    return np.concatenate([row[..., :3], matrix_to_quat(R)], axis=-1)


def actions_from_poses(X_AT: ArrayLike, gripper: ArrayLike) -> F:
    """Action rows ``(..., 10)`` from TCP poses ``(..., 7)`` in ``A`` and gripper commands ``(...)``."""
    return np.concatenate([pose_to_9d(X_AT), np.asarray(gripper, dtype=np.float64)[..., None]], axis=-1)


def poses_from_actions(actions: ArrayLike) -> tuple[F, F]:
    """TCP poses ``(..., 7)`` in ``A`` and gripper commands ``(...)`` in [0, 1] of action rows."""
    actions = np.asarray(actions, dtype=np.float64)
    return pose_from_9d(actions[..., :9]), np.clip(actions[..., 9], 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class SkillExample:
    """One instance of a skill, as the learners see it.

    ``skill`` the skill key (``SkillSegment.key``); ``entities`` its ``E`` entities, anchor
    last; ``points`` ``float32 (N, 3)`` the entities' points at the skill's start in ``A``
    (fused over the camera views); ``point_entity`` ``int (N,)`` which entity each point
    belongs to (an index into ``entities``); ``X_WA`` ``(7,)`` the anchor frame in ``W``;
    ``start`` ``(10,)`` the action row of the TCP and gripper at the start; ``actions``
    ``(H, 10)`` the demonstrated actions, resampled to ``H`` rows evenly over the segment;
    ``effects`` ``(E, 9)`` each entity's rigid motion over the skill (identity rows for
    entities that do not move); ``duration_s`` the segment's length; ``source`` where it
    came from (demo folder and frames), for messages.
    """

    skill: str
    entities: tuple[str, ...]
    points: NDArray[np.float32]
    point_entity: NDArray[np.int64]
    X_WA: F
    start: F
    actions: F
    effects: F
    duration_s: float
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "entities", tuple(self.entities))
        E = len(self.entities)
        points = _frozen(self.points, np.float32)
        labels = _frozen(self.point_entity, np.int64)
        _require(points.ndim == 2 and points.shape[1] == 3 and points.shape[0] > 0, f"points must be (N, 3), got {points.shape}")
        _require(labels.shape == points.shape[:1], f"point_entity must be ({points.shape[0]},), got {labels.shape}")
        _require(bool(np.all((labels >= 0) & (labels < E))), f"point_entity must index the {E} entities")
        X_WA = _frozen(self.X_WA, np.float64)
        _require(X_WA.shape == (7,), f"X_WA must be (7,), got {X_WA.shape}")
        start = _frozen(self.start, np.float64)
        _require(start.shape == (ACTION_SIZE,), f"start must be ({ACTION_SIZE},), got {start.shape}")
        actions = _frozen(self.actions, np.float64)
        _require(actions.ndim == 2 and actions.shape[1] == ACTION_SIZE, f"actions must be (H, {ACTION_SIZE}), got {actions.shape}")
        effects = _frozen(self.effects, np.float64)
        _require(effects.shape == (E, EFFECT_SIZE), f"effects must be ({E}, {EFFECT_SIZE}), got {effects.shape}")
        _require(self.duration_s > 0, f"duration_s must be positive, got {self.duration_s}")
        for name, value in (("points", points), ("point_entity", labels), ("X_WA", X_WA), ("start", start),
                            ("actions", actions), ("effects", effects)):
            object.__setattr__(self, name, value)

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[0])


@dataclass(frozen=True, eq=False)
class SkillQuery:
    """What a sampler or effect model is asked about: a skill key, its entities' points
    ``float32 (N, 3)`` in ``A`` with ``point_entity`` ``int (N,)``, and the ``start`` action row
    ``(10,)`` (TCP and gripper now, in ``A``)."""

    skill: str
    points: NDArray[np.float32]
    point_entity: NDArray[np.int64]
    start: F

    def __post_init__(self) -> None:
        points = _frozen(self.points, np.float32)
        _require(points.ndim == 2 and points.shape[1] == 3 and points.shape[0] > 0, f"points must be (N, 3), got {points.shape}")
        labels = _frozen(self.point_entity, np.int64)
        _require(labels.shape == points.shape[:1], f"point_entity must be ({points.shape[0]},), got {labels.shape}")
        start = _frozen(self.start, np.float64)
        _require(start.shape == (ACTION_SIZE,), f"start must be ({ACTION_SIZE},), got {start.shape}")
        for name, value in (("points", points), ("point_entity", labels), ("start", start)):
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, example: SkillExample) -> SkillQuery:
        """The query a training example answers."""
        return cls(example.skill, example.points, example.point_entity, example.start)
