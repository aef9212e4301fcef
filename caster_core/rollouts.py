"""What every twin's ``Simulator.rollout`` checks and how it clocks frames: the shapes of the
joint and gripper targets, a positive finite fps, and the physics steps done at the end of each
frame (frame ``t`` ends after ``round((t + 1) / (fps * timestep_s))`` steps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.types import RolloutBatch

__all__ = ["check_rollout_targets", "frame_ends", "join_pieces"]

F = NDArray[np.float64]


def check_rollout_targets(joint_targets: F, gripper_targets: F, fps: float, arm_joints: Sequence[str]) -> tuple[F, F]:
    """``joint_targets`` ``(B, T, J)`` and ``gripper_targets`` ``(B, T)`` as float arrays, with
    ``J = len(arm_joints)``; :class:`BadInputError` for other shapes or a bad ``fps``."""
    J = len(arm_joints)
    q = np.asarray(joint_targets, dtype=np.float64)
    g = np.asarray(gripper_targets, dtype=np.float64)
    if q.ndim != 3 or q.shape[2] != J or q.shape[1] < 1 or q.shape[0] < 1:
        raise BadInputError(
            f"joint_targets must be (B, T, {J}) with B, T >= 1, got shape {q.shape}",
            f"one target per arm joint ({', '.join(arm_joints)}) per frame",
        )
    if g.shape != q.shape[:2]:
        raise BadInputError(f"gripper_targets must have shape {q.shape[:2]} (B, T), got shape {g.shape}")
    if not (isinstance(fps, int | float | np.floating | np.integer) and math.isfinite(fps) and fps > 0):
        raise BadInputError(f"fps must be positive and finite, got {fps!r}")
    return q, g


def frame_ends(num_frames: int, fps: float, timestep_s: float) -> NDArray[np.int64]:
    """``(T,)`` physics steps done at the end of each frame; :class:`BadInputError` when a
    frame is shorter than one step."""
    ends = np.round(np.arange(1, num_frames + 1) / (fps * timestep_s)).astype(np.int64)
    if ends[0] < 1 or np.any(np.diff(ends) < 1):
        raise BadInputError(
            f"frames at {fps} fps are shorter than the physics step of {timestep_s} s",
            "lower the fps or the simulator's timestep_s",
        )
    return ends


def join_pieces(pieces: Sequence[RolloutBatch]) -> RolloutBatch:
    """One-row rollouts of consecutive pieces (``Simulator.advance``) as one: frames joined,
    contact-force peaks the largest, joint-limit margins the smallest, unstable if any piece was."""
    return RolloutBatch(
        object_names=pieces[0].object_names,
        object_poses=np.concatenate([p.object_poses for p in pieces], axis=1),
        ee_poses=np.concatenate([p.ee_poses for p in pieces], axis=1),
        joint_positions=np.concatenate([p.joint_positions for p in pieces], axis=1),
        peak_contact_force_n=np.max([p.peak_contact_force_n for p in pieces], axis=0),
        joint_limit_margin=np.min([p.joint_limit_margin for p in pieces], axis=0),
        unstable=np.any([p.unstable for p in pieces], axis=0),
    )
