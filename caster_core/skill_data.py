"""Skill examples from demonstrations: entity point clouds, anchor frames, actions and effects.

For each skill segment of a demonstration (from a TemporalSegmenter):

- **Anchor frame** ``A``: the anchor entity's pose at the segment's start. The twin's scene gives
  every object's initial pose; an object that an earlier skill of the same demonstration
  carried is where the gripper-attached transform put it at that skill's end (the pose it was
  grasped at, moved as the TCP moved). Fixed objects never move.
- **Points**: every camera's recorded frame at (or just before) the segment's start, segmented
  by a :class:`~caster_core.protocols.Segmenter` (it never sees the twin's truth) with the
  task's descriptions; the masked pixels' depth back-projected to ``W``, fused over the views,
  at most ``max_points`` per entity (a seeded subsample), then expressed in ``A``.
- **Actions**: ``horizon`` rows evenly over the segment: the commanded TCP (forward kinematics
  of the joint targets) in ``A`` and the gripper command.
- **Effects**: per entity its rigid motion over the segment, ``X_A0A1``. Fixed objects: the
  identity. Others: ICP of the entity's points at the end of the segment onto those at its
  start, started from the gripper-attached motion (an object held in the segment) or the
  identity, and from turns of that about the anchor's axes (a released mug swings); the best
  fit wins. An entity hinged to a fixed parent (a door) turns about its hinge only: the angle
  the hand swept about the hinge axis while the gripper was closed in the segment (none when
  it never closed), kept
  unless a turn within 20 deg of it fits the end points clearly better. An entity without
  points on either side keeps its start guess.

Shapes: ``N`` points; poses ``[x, y, z, qw, qx, qy, qz]``; matrices ``(4, 4)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration, SkillSegment
from caster_core.geometry import (
    IDENTITY_POSE,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_angle,
    quat_from_rotvec,
    quat_to_matrix,
)
from caster_core.pointclouds import pixel_points_W
from caster_core.scene import initial_poses
from caster_core.skills import SkillExample, actions_from_poses, pose_to_9d
from caster_core.types import Observation

F = NDArray[np.float64]


@dataclass(frozen=True)
class ExtractionSettings:
    """``horizon`` action rows per example; at most ``max_points`` points per entity and view
    set; ``icp_iterations`` per start; ``icp_turns_deg`` the turns about each anchor axis that
    ICP also starts from; an entity the gripper does not hold in the segment (it can be pushed,
    not spun) turns at most ``icp_max_unheld_turn_deg`` from its guess; a fit replaces the start guess only when it lowers the mean distance by
    ``icp_min_gain_m`` and 30 % (symmetric objects fit nearly as well turned); ``seed`` of the
    point subsample; ``trim_still_tail_s``: a segment ends that long after the TCP and the
    gripper command last moved (a demonstration's idle end is not part of its last skill;
    None keeps it)."""

    horizon: int = 32
    max_points: int = 1024
    icp_iterations: int = 25
    icp_turns_deg: tuple[float, ...] = (-90.0, -67.5, -45.0, -22.5, 22.5, 45.0, 67.5, 90.0)
    icp_min_gain_m: float = 0.002
    icp_max_unheld_turn_deg: float = 20.0
    trim_still_tail_s: float | None = 0.25
    seed: int = 0


@dataclass(frozen=True, eq=False)
class SegmentData:
    """What extraction saw for one segment: the example, the masks it segmented per camera
    (entity -> ``bool (H, W)``) at the start, the camera frame positions used, and the fitted
    effect residuals (m, mean nearest-neighbour distance; NaN where not fitted)."""

    example: SkillExample
    segment: SkillSegment
    masks: Mapping[str, Mapping[str, NDArray[np.bool_]]]
    positions: Mapping[str, int]
    residuals_m: tuple[float, ...] = field(default_factory=tuple)


def fuse_points(observations: Sequence[Observation], masks: Sequence[Mapping[str, NDArray[np.bool_]]],
                entities: Sequence[str], max_points: int, rng: np.random.Generator) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Points ``(N, 3)`` in ``W`` of the masked pixels of every view and the entity index of each."""
    points, labels = [], []
    for k, name in enumerate(entities):
        found = []
        for observation, view in zip(observations, masks):
            mask = np.asarray(view.get(name, np.zeros(observation.depth.shape, bool)), bool)
            p = pixel_points_W(observation)[mask]
            found.append(p[np.isfinite(p).all(axis=1)])
        p = np.concatenate(found) if found else np.zeros((0, 3))
        if len(p) > max_points:
            p = p[np.sort(rng.choice(len(p), max_points, replace=False))]
        points.append(p)
        labels.append(np.full(len(p), k, np.int64))
    return np.concatenate(points).astype(np.float32), np.concatenate(labels)


def _nearest(source: F, target: F) -> tuple[NDArray[np.int64], F]:
    """For each source point the index of and distance to its nearest target point."""
    best = np.empty(len(source), np.int64)
    dist = np.empty(len(source))
    for start in range(0, len(source), 512):
        chunk = source[start:start + 512]
        d2 = ((chunk[:, None, :] - target[None, :, :]) ** 2).sum(axis=-1)
        best[start:start + 512] = np.argmin(d2, axis=1)
        dist[start:start + 512] = np.sqrt(d2[np.arange(len(chunk)), best[start:start + 512]])
    return best, dist


def icp(source: F, target: F, init: F, iterations: int, trim: float = 0.8) -> tuple[F, float]:
    """Rigid ``T`` ``(4, 4)`` with ``T source ~ target`` by trimmed point-to-point ICP from
    ``init`` (each step fits the best ``trim`` share of nearest-neighbour pairs by SVD); returns
    it and the final mean distance (m) of those pairs."""
    T = np.array(init, dtype=np.float64)
    for _ in range(iterations):
        moved = source @ T[:3, :3].T + T[:3, 3]
        index, dist = _nearest(moved, target)
        keep = np.argsort(dist)[: max(3, int(trim * len(dist)))]
        a, b = moved[keep], target[index[keep]]
        ca, cb = a.mean(axis=0), b.mean(axis=0)
        U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        step = np.eye(4)
        step[:3, :3], step[:3, 3] = R, cb - R @ ca
        T = step @ T
        if np.linalg.norm(step[:3, 3]) < 1e-5 and float(quat_angle(matrix_to_quat(R), IDENTITY_POSE[3:])) < 1e-4:
            break
    return T, _trimmed_distance(source, target, T, trim)


def _trimmed_distance(source: F, target: F, T: F, trim: float = 0.8) -> float:
    """The mean distance (m) of the best ``trim`` share of ``source`` ``(N, 3)`` moved by ``T``
    ``(4, 4)`` to its nearest ``target`` ``(M, 3)`` points."""
    _, dist = _nearest(source @ T[:3, :3].T + T[:3, 3], target)
    return float(np.sort(dist)[: max(3, int(trim * len(dist)))].mean())


def _clearly_better(kept: float, best: float, min_gain_m: float) -> bool:
    """Whether a fit's distance ``best`` beats the guess's ``kept`` (m) by ``min_gain_m`` and 30 %:
    a symmetric object (a mug turned about its axis) fits nearly as well turned."""
    return kept - best >= max(min_gain_m, 0.3 * kept)


def _turned(init: F, axis_W: F, angle: float, about: F) -> F:
    """``init`` followed by a turn of ``angle`` (rad) about ``axis_W`` through ``about``."""
    turn = np.eye(4)
    turn[:3, :3] = quat_to_matrix(quat_from_rotvec(np.asarray(axis_W) * angle))
    turn[:3, 3] = about - turn[:3, :3] @ about
    return turn @ init


class DemoScene:
    """The poses a learner may know of a demonstration's objects: the twin's initial poses,
    moved by the gripper-attached transform of the skills that carried them."""

    def __init__(self, demo: Demonstration, X_WT: F) -> None:
        self.demo = demo
        self.X_WT = X_WT  # (T, 4, 4) commanded TCP
        self.poses = dict(initial_poses(demo.task.scene))
        self.fixed = {o.name for o in demo.task.scene.objects if o.fixed}

    def carried(self, start: int, end: int) -> F:
        """``(4, 4)`` the ``W`` motion the gripper-attached transform gives a held object from
        ``start`` to ``end``: ``X_WT(end) X_WT(start)^-1``."""
        return self.X_WT[end] @ np.linalg.inv(self.X_WT[start])

    def hinge_W(self, name: str) -> tuple[F, F] | None:
        """For an object hinged to a fixed parent (a door on its cabinet): the hinge's unit
        axis ``(3,)`` and a point on it ``(3,)`` in ``W``; None for any other object."""
        obj = self.demo.task.scene.object(name)
        if obj.attached is None or obj.attached.parent not in self.fixed:
            return None
        X_WP = self.poses[obj.attached.parent]
        return X_WP[:3, :3] @ obj.attached.axis_unit(), (X_WP @ np.array([*obj.attached.anchor, 1.0]))[:3]

    def move(self, name: str, motion: F) -> None:
        """Apply ``motion`` (a ``W`` motion) to ``name``'s known pose (fixed objects stay)."""
        if name not in self.fixed:
            self.poses[name] = motion @ self.poses[name]


def commanded_tcp(demo: Demonstration) -> F:
    """``(T, 4, 4)`` the commanded TCP in ``W`` (forward kinematics of the joint targets)."""
    from caster_core.kinematics import RobotKinematics

    kinematics = RobotKinematics.load(demo.task.scene.robot.name)
    X_WB = pose_to_matrix(np.asarray(demo.task.scene.robot.base_pose, float))
    X_BT = kinematics.tcp_pose(demo.joint_targets)
    return np.einsum("ij,tjk->tik", X_WB, np.stack([pose_to_matrix(p) for p in X_BT]))


def _last_motion(X_WT: F, gripper: F, start: int, end: int, hold: int) -> int:
    """The last frame in ``[start, end]`` where the TCP moved more than 0.1 mm or the gripper
    command changed since the frame before, plus ``hold`` frames (at most ``end``)."""
    step = np.linalg.norm(np.diff(X_WT[start:end + 1, :3, 3], axis=0), axis=1)
    grip = np.abs(np.diff(gripper[start:end + 1]))
    moving = np.flatnonzero((step > 1e-4) | (grip > 1e-3))
    return end if moving.size == 0 else min(end, start + int(moving[-1]) + 1 + hold)


def _views(demo: Demonstration, frame: int) -> tuple[list[Observation], dict[str, int]]:
    positions = {camera.name: camera.nearest(frame) for camera in demo.cameras}
    return [camera.observation(positions[camera.name]) for camera in demo.cameras], positions


def examples_from_demo(demo: Demonstration, segments: Sequence[SkillSegment], segmenter: object,
                       settings: ExtractionSettings = ExtractionSettings(), source: str = "") -> list[SegmentData]:
    """One :class:`SegmentData` per segment of ``demo`` (see the module docstring)."""
    rng = np.random.default_rng(settings.seed)
    X_WT = commanded_tcp(demo)
    known = DemoScene(demo, X_WT)
    descriptions = demo.task.object_descriptions()
    T = demo.num_frames
    out = []
    for segment in segments:
        start, end = segment.start, min(segment.end, T) - 1
        if settings.trim_still_tail_s is not None:
            end = _last_motion(X_WT, demo.gripper_targets, start, end, int(round(settings.trim_still_tail_s * demo.fps)))
        entities = tuple(segment.entities)
        wanted = {name: descriptions.get(name, name.replace("_", " ")) for name in entities}
        views, positions = _views(demo, start)
        masks = [segmenter.segment(view, wanted) for view in views]
        points_W, labels = fuse_points(views, masks, entities, settings.max_points, rng)
        X_WA = known.poses[segment.anchor].copy()
        X_AW = np.linalg.inv(X_WA)
        points_A = (points_W.astype(np.float64) @ X_AW[:3, :3].T + X_AW[:3, 3]).astype(np.float32)
        rows = np.linspace(start, end, settings.horizon).round().astype(int)
        X_AT = np.einsum("ij,tjk->tik", X_AW, X_WT[rows])
        actions = actions_from_poses(np.stack([matrix_to_pose(x) for x in X_AT]), demo.gripper_targets[rows])
        start_row = actions_from_poses(matrix_to_pose(X_AW @ X_WT[start]), demo.gripper_targets[start])
        # the object held in the segment: the one the gripper holds at its end or start (not the anchor)
        closed = demo.gripper_targets[[start, end]] > 0.5
        held = entities[0] if len(entities) > 1 and closed.any() else None
        end_views, _ = _views(demo, end)
        end_masks = [segmenter.segment(view, wanted) for view in end_views]
        effects, residuals = [], []
        for k, name in enumerate(entities):
            if name in known.fixed:
                motion_W, residual = np.eye(4), float("nan")
            else:
                release = end
                if name == held:
                    # held until the gripper opens (or to the end)
                    opened = np.flatnonzero(demo.gripper_targets[start:end + 1] < 0.5)
                    later = opened[opened > 0]
                    release = start + int(later[0]) if later.size else end
                hinge = known.hinge_W(name)
                if hinge is not None:
                    axis_W, about_W = hinge
                    grasp = _held_span(demo.gripper_targets, start, end)
                    guess_rad = 0.0 if grasp is None else _swept_angle(axis_W, about_W, X_WT[grasp[0], :3, 3], X_WT[grasp[1], :3, 3])
                    end_points, _ = fuse_points(end_views, end_masks, [name], settings.max_points, rng)
                    motion_W, residual = fit_hinge(points_W[labels == k], end_points, axis_W, about_W, guess_rad, settings.icp_min_gain_m)
                else:
                    guess = known.carried(start, release) if name == held else np.eye(4)
                    motion_W, residual = _fit_motion(points_W[labels == k], views, end_views, end_masks, name, guess, X_WA, settings, rng,
                                                     max_turn_deg=None if name == held else settings.icp_max_unheld_turn_deg)
            effects.append(pose_to_9d(matrix_to_pose(X_AW @ motion_W @ X_WA)))
            residuals.append(residual)
        if held is not None:
            known.move(held, _motion_of(effects[0], X_WA))
        example = SkillExample(
            skill=segment.key, entities=entities, points=points_A if len(points_A) else np.zeros((1, 3), np.float32),
            point_entity=labels if len(labels) else np.zeros(1, np.int64), X_WA=matrix_to_pose(X_WA), start=start_row,
            actions=actions, effects=np.stack(effects), duration_s=(end - start + 1) / demo.fps,
            source=f"{source} frames [{segment.start}, {segment.end})",
        )
        out.append(SegmentData(example, segment, {c.name: dict(m) for c, m in zip(demo.cameras, masks)}, positions, tuple(residuals)))
    return out


def _motion_of(effect_row: F, X_WA: F) -> F:
    """The ``W``-frame motion of an effect row given in ``A``."""
    from caster_core.skills import pose_from_9d

    return X_WA @ pose_to_matrix(pose_from_9d(effect_row)) @ np.linalg.inv(X_WA)


def _held_span(gripper: F, start: int, end: int) -> tuple[int, int] | None:
    """The first frame in ``[start, end]`` the gripper command is closed (0.5 or more) and the
    first after it that it is open again (or ``end``); None where it never closes."""
    closed = np.flatnonzero(np.asarray(gripper[start:end + 1]) >= 0.5)
    if closed.size == 0:
        return None
    first = start + int(closed[0])
    opened = np.flatnonzero(np.asarray(gripper[first:end + 1]) < 0.5)
    return first, first + int(opened[0]) if opened.size else end


def _swept_angle(axis_W: F, about_W: F, p_start: F, p_end: F) -> float:
    """The signed angle (rad, right-handed about ``axis_W``) that carries ``p_start`` ``(3,)``
    to ``p_end`` about the axis through ``about_W``, both projected onto its normal plane."""
    a, b = np.asarray(p_start, float) - about_W, np.asarray(p_end, float) - about_W
    a, b = a - (a @ axis_W) * axis_W, b - (b @ axis_W) * axis_W
    return float(np.arctan2(axis_W @ np.cross(a, b), a @ b))


def fit_hinge(start_points: F, end_points: F, axis_W: F, about_W: F, guess_rad: float, min_gain_m: float = 0.002) -> tuple[F, float]:
    """The ``W`` motion ``(4, 4)`` of a hinged entity from its points at a segment's start
    ``(N, 3)`` to those at its end ``(M, 3)`` (m, in ``W``): a turn about the hinge
    (``axis_W`` through ``about_W``) by the angle of ``guess_rad`` + [-20, 20] deg (1 deg
    apart) whose turned start points lie nearest the end points (trimmed mean distance), and
    that distance (m). The guess (the hand's swept angle) is kept unless a turn explains the
    end clearly better (by ``min_gain_m`` and 30 %), as :func:`_fit_motion` keeps its guess:
    the entity's visible face changes as it turns, so a free six-degree fit drifts, and the
    hinge leaves one degree of freedom. With fewer than 10 points on a side: the guess, NaN."""
    guess = _turned(np.eye(4), axis_W, guess_rad, about_W)
    if len(start_points) < 10 or len(end_points) < 10:
        return guess, float("nan")
    source, target = np.asarray(start_points, float), np.asarray(end_points, float)

    turns = [_turned(np.eye(4), axis_W, guess_rad + np.radians(d), about_W) for d in range(-20, 21)]
    scores = [_trimmed_distance(source, target, T) for T in turns]
    best = int(np.argmin(scores))
    kept = _trimmed_distance(source, target, guess)
    return (turns[best], scores[best]) if _clearly_better(kept, scores[best], min_gain_m) else (guess, kept)


def _fit_motion(start_points: F, views: Sequence[Observation], end_views: Sequence[Observation],
                end_masks: Sequence[Mapping[str, NDArray[np.bool_]]], name: str, guess: F, X_WA: F,
                settings: ExtractionSettings, rng: np.random.Generator, max_turn_deg: float | None = None) -> tuple[F, float]:
    """The ``W`` motion of entity ``name`` from its ``start_points`` to its points in the end
    views, by ICP from ``guess`` and turns of it about the anchor's axes; a fit that turns the
    entity more than ``max_turn_deg`` away from the guess is not taken."""
    end_points, _ = fuse_points(end_views, end_masks, [name], settings.max_points, rng)
    if len(start_points) < 10 or len(end_points) < 10:
        return guess, float("nan")
    source, target = np.asarray(start_points, float), np.asarray(end_points, float)
    about = target.mean(axis=0)
    starts = [guess] + [_turned(guess, X_WA[:3, axis], np.radians(a), about) for axis in range(3) for a in settings.icp_turns_deg]
    best, best_residual = guess, np.inf
    for init in starts:
        T, residual = icp(source, target, init, settings.icp_iterations)
        turn = np.degrees(float(quat_angle(matrix_to_quat(T[:3, :3]), matrix_to_quat(guess[:3, :3]))))
        if residual < best_residual and (max_turn_deg is None or turn <= max_turn_deg):
            best, best_residual = T, residual
    kept = _trimmed_distance(source, target, guess)
    return (best, best_residual) if _clearly_better(kept, best_residual, settings.icp_min_gain_m) else (guess, kept)
