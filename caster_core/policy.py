"""Closed-loop policies: what a :class:`~caster_core.protocols.Policy` sees each control step and
what it answers, and the point cloud both training and the closed-loop runner build from depth.

Each control step a policy gets a :class:`PolicyObservation`: the scene's point cloud in ``W``,
fused from the depth of every scene camera at that step (no segmentation: the table, the
objects and whatever of the robot the cameras see, cropped to a workspace box), and, for
policies that use it, the robot's own state (proprioception). It answers a :class:`PolicyStep`:
TCP targets ``X_WT`` and gripper commands for the next ``K`` frames of the task clock, the first
for the frame after the observation, and whether the episode is over.

:func:`scene_points` makes the cloud of one step from RGB-D pictures, :func:`demo_observations`
the observations of a recorded demonstration (its camera frames, every ``stride``-th clock
frame) with the commanded TCP and gripper that followed each, so that a policy learns from
the same cloud the runner (:mod:`caster_core.closed_loop`) gives it.

Shapes: ``N`` points, ``K`` frames, ``T`` clock frames. Poses are ``(4, 4)`` matrices.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration
from caster_core.errors import BadInputError
from caster_core.pointclouds import pixel_points_W
from caster_core.types import Observation, _frozen

__all__ = ["CloudSettings", "DemoFrame", "PolicyObservation", "PolicyStep", "demo_observations", "motion_progress", "scene_points"]

F = NDArray[np.float64]

@dataclass(frozen=True)
class CloudSettings:
    """The workspace box in ``W`` (m) whose points a policy sees, ``(x_min, x_max, y_min,
    y_max, z_min, z_max)`` (``z_min`` above the table top leaves the table out), and at most
    ``max_points`` of them (a seeded uniform subsample of the fused views)."""

    workspace_W: tuple[float, float, float, float, float, float] = (0.1, 1.0, -0.55, 0.55, 0.005, 0.8)
    max_points: int = 8192

    def __post_init__(self) -> None:
        box = tuple(float(v) for v in self.workspace_W)
        if len(box) != 6 or not (box[0] < box[1] and box[2] < box[3] and box[4] < box[5]):
            raise BadInputError(f"workspace_W must be (x_min, x_max, y_min, y_max, z_min, z_max) with min < max, got {self.workspace_W}",
                                "for example (0.1, 1.0, -0.55, 0.55, 0.005, 0.8)")
        if int(self.max_points) < 1:
            raise BadInputError(f"max_points must be at least 1, got {self.max_points}", "8192 keeps a 2-camera view's detail")
        object.__setattr__(self, "workspace_W", box)
        object.__setattr__(self, "max_points", int(self.max_points))

    def inside(self, points_W: NDArray[np.floating]) -> NDArray[np.bool_]:
        """``bool (N,)``: which points ``(N, 3)`` lie in the workspace box."""
        p = np.asarray(points_W)
        x0, x1, y0, y1, z0, z1 = self.workspace_W
        return ((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
                & (p[:, 2] >= z0) & (p[:, 2] <= z1))


def scene_points(views: Sequence[Observation], settings: CloudSettings, rng: np.random.Generator) -> NDArray[np.float32]:
    """``float32 (N, 3)``: every pixel with depth of every view back-projected to ``W``, the
    points inside the workspace box kept, at most ``settings.max_points`` of them (drawn by
    ``rng`` without replacement, in their original order)."""
    found = []
    for view in views:
        p = pixel_points_W(view).reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        found.append(p[settings.inside(p)])
    points = np.concatenate(found) if found else np.zeros((0, 3))
    if len(points) > settings.max_points:
        points = points[np.sort(rng.choice(len(points), settings.max_points, replace=False))]
    return points.astype(np.float32)


def _pose_matrix(name: str, value: F) -> F:
    """``value`` as a rigid ``(4, 4)``; BadInputError otherwise."""
    X = np.asarray(value, dtype=np.float64)
    if X.shape != (4, 4) or not np.isfinite(X).all():
        raise BadInputError(f"{name} must be a finite (4, 4) pose, got shape {X.shape}", "a homogeneous matrix X_WT in W")
    return X


@dataclass(frozen=True, eq=False)
class PolicyObservation:
    """What a policy sees at one control step.

    ``points_W`` ``float32 (N, 3)`` the scene's points in ``W`` (m) at this step, fused from the
    scene cameras' depth and cropped to the workspace (:func:`scene_points`); ``tcp_W`` the
    robot's TCP ``X_WT`` ``(4, 4)`` and ``grip`` its last gripper command in [0, 1]
    (proprioception; None where the caller does not give it); ``time_s`` the task clock's time
    (s) of the observation."""

    points_W: NDArray[np.float32]
    time_s: float = 0.0
    tcp_W: F | None = None
    grip: float | None = None

    def __post_init__(self) -> None:
        points = np.asarray(self.points_W)
        if points.ndim != 2 or points.shape[1] != 3:
            raise BadInputError(f"points_W must be (N, 3), got shape {points.shape}", "one row [x, y, z] in W per point")
        if points.dtype != np.float32:
            raise BadInputError(f"points_W must be float32, got {points.dtype}", "convert with points.astype(np.float32)")
        if not np.isfinite(points).all():
            raise BadInputError("points_W holds non-finite values", "drop the pixels without depth before fusing")
        object.__setattr__(self, "points_W", _frozen(points, np.float32))
        if not np.isfinite(self.time_s):
            raise BadInputError(f"time_s must be finite, got {self.time_s}", "the task clock's time of the observation (s)")
        object.__setattr__(self, "time_s", float(self.time_s))
        if self.tcp_W is not None:
            object.__setattr__(self, "tcp_W", _frozen(_pose_matrix("tcp_W", self.tcp_W)))
        if self.grip is not None:
            if not 0.0 <= float(self.grip) <= 1.0:
                raise BadInputError(f"grip must be in [0, 1], got {self.grip}", "0 open, 1 closed")
            object.__setattr__(self, "grip", float(self.grip))

    @property
    def num_points(self) -> int:
        return int(self.points_W.shape[0])


@dataclass(frozen=True, eq=False)
class PolicyStep:
    """What a policy answers: TCP targets ``X_WT`` ``(K, 4, 4)`` in ``W`` and gripper commands
    ``grip`` ``(K,)`` in [0, 1] (0 open, 1 closed) for the next ``K`` >= 1 frames of the task
    clock, the first for the frame after the observation; ``done``: the policy holds the
    episode over (its progress head says the last skill has ended), so the runner holds the
    last target for the rest of the clock. The constructor checks shapes, finiteness and the
    gripper's range; the contract checks that the rotations are rotations."""

    X_WT: F
    grip: F
    done: bool = False

    def __post_init__(self) -> None:
        X = np.asarray(self.X_WT, dtype=np.float64)
        g = np.asarray(self.grip, dtype=np.float64)
        if X.ndim != 3 or X.shape[1:] != (4, 4) or X.shape[0] < 1:
            raise BadInputError(f"X_WT must be (K, 4, 4) with K >= 1, got shape {X.shape}", "one TCP pose per coming frame")
        if g.shape != (X.shape[0],):
            raise BadInputError(f"grip must be ({X.shape[0]},), one per target, got shape {g.shape}", "one gripper command per coming frame")
        if not (np.isfinite(X).all() and np.isfinite(g).all()):
            raise BadInputError("a policy step holds non-finite targets", "check the policy's output")
        if g.min() < 0.0 or g.max() > 1.0:
            raise BadInputError(f"grip must be in [0, 1], got [{g.min():.3g}, {g.max():.3g}]", "0 open, 1 closed")
        object.__setattr__(self, "X_WT", _frozen(X))
        object.__setattr__(self, "grip", _frozen(g))
        object.__setattr__(self, "done", bool(self.done))

    @property
    def num_frames(self) -> int:
        return int(self.X_WT.shape[0])


@dataclass(frozen=True, eq=False)
class DemoFrame:
    """One training observation of a demonstration: clock frame ``frame`` and what a policy
    would have seen at its end (``time_s = frame / fps``); a learner takes its targets from
    the demonstration's commanded TCP and gripper after ``frame``."""

    frame: int
    observation: PolicyObservation


def demo_observations(demo: Demonstration, settings: CloudSettings, seed: int, X_WT: F | None = None) -> list[DemoFrame]:
    """The observations of ``demo``'s recorded camera frames (every frame the first camera
    recorded, each camera's frame at or before it), clouds by :func:`scene_points` with a
    generator seeded by ``seed`` and the frame; proprioception from ``X_WT`` ``(T, 4, 4)`` (the
    commanded TCP; default :func:`caster_core.skill_data.commanded_tcp`) and the gripper
    command at that frame."""
    if X_WT is None:
        from caster_core.skill_data import commanded_tcp

        X_WT = commanded_tcp(demo)
    out = []
    for frame in demo.cameras[0].frame_indices:
        frame = int(frame)
        views = [camera.observation(camera.nearest(frame)) for camera in demo.cameras]
        points = scene_points(views, settings, np.random.default_rng([int(seed), frame]))
        out.append(DemoFrame(frame, PolicyObservation(points, time_s=frame / demo.fps, tcp_W=X_WT[frame],
                                                      grip=float(np.clip(demo.gripper_targets[frame], 0.0, 1.0)))))
    return out


def motion_progress(X_WT: F, gripper: F, start: int = 0, end: int | None = None) -> F:
    """``(T,)`` each frame's share of the motion of frames ``[start, end)`` (default: the whole
    clock): ``(t - start) / (t_last - start)``, ``t_last`` the last frame of the span where the
    commanded TCP ``X_WT`` ``(T, 4, 4)`` moved more than 0.1 mm or the gripper command ``(T,)``
    changed; 0 before the span, 1 from ``t_last`` on (what a progress head learns)."""
    X_WT, gripper = np.asarray(X_WT, float), np.asarray(gripper, float)
    end = len(X_WT) if end is None else int(end)
    step = np.linalg.norm(np.diff(X_WT[start:end, :3, 3], axis=0), axis=1)
    grip = np.abs(np.diff(gripper[start:end]))
    moving = np.flatnonzero((step > 1e-4) | (grip > 1e-3))
    last = start + (int(moving[-1]) + 1 if moving.size else 1)
    return np.clip((np.arange(len(X_WT)) - start) / max(last - start, 1), 0.0, 1.0)
