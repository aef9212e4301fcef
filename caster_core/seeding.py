"""Seeding an optimization run from one video: an object track -> an initial decision vector.

:func:`detect_motion` finds when the target object starts and stops moving in its track;
:func:`seed_from_track` picks a grasp (:func:`caster_core.grasps.choose_grasp`), builds the TCP
path that does what the video shows, fits it with :func:`caster_core.trajectory.fit_spline`
and encodes it with a :class:`~caster_core.trajectory.TrajectoryParameterization`.

The path, on the parameterization's clock (frame ``i`` at ``i / fps``):

1. from the home TCP pose to the pre-grasp (``approach_m`` above the grasp along the approach)
   in ``approach_s`` (at least ``min_approach_s``, at most ``max_tcp_speed_m_s`` on average),
   then hold;
2. descend to the grasp in ``descend_s``, arriving at ``close_s``, when the gripper starts
   closing; hold while it closes (``gripper_ramp_s``) and settles (``settle_s``);
3. carry: ``X_WT(t) = X_WO(t) * X_OT`` while the object moves in the video;
4. hold for ``settle_s`` after the object stops, open (``open_s``), wait for the fingers
   (``gripper_ramp_s``), retreat ``retreat_m`` straight up in ``retreat_s``, hold to the end;
   an object that stops in the air (a pour held still) or still moves at the end is never let
   go, one the tracker lost before the end is let go where it was last seen.

Each move uses a cosine speed profile (zero speed at both ends); orientations turn about one
axis (``R_a exp(s log(R_a^T R_b))``). When the video's object moves too early for steps 1-2, the
carry starts later (``time_shift_s``) and is played faster (``carry_scale`` < 1, down to
``min_carry_scale``) so that it still ends when the video's does; when it would end too late
for step 4 it is played faster still. By default the track is anchored to the scene: its motion
relative to its resting pose is applied to the object's scene pose, so the grasp closes where
the twin's object really is (``anchor_offset_m`` records how far the track's resting pose was
from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    normalize_quat,
    pose_to_matrix,
    quat_angle,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    rotvec_from_quat,
)
from caster_core.grasps import GraspChoice, choose_grasp
from caster_core.kinematics import RobotKinematics
from caster_core.scene import SceneSpec, initial_poses
from caster_core.shapes import object_aabb
from caster_core.trajectory import (
    GripperSchedule,
    JointPlan,
    TrajectoryParameterization,
    fit_spline,
    nearest_equivalent,
)
from caster_core.types import ObjectTrack

__all__ = [
    "MOVE_THRESHOLD_M",
    "MOVE_THRESHOLD_RAD",
    "MIN_CONFIDENCE",
    "MotionSegment",
    "Seed",
    "SeedDiagnostics",
    "detect_motion",
    "seed_from_track",
]

F = NDArray[np.float64]

MOVE_THRESHOLD_M = 0.02
"""The object counts as moved when its (median-filtered) position stays more than this far
from its resting position (m) for :data:`SUSTAIN_FRAMES` frames; the onset is then the last
frame before within half of it. Monocular trackers err by 1-3 cm at rest, hence 2 cm."""

MOVE_THRESHOLD_RAD = 0.35
"""... or its (median-filtered) orientation stays turned more than this from its resting
orientation (rad); trackers' rotation noise at rest reaches 0.3 rad."""

MIN_CONFIDENCE = 0.3
"""Frames that are invisible or tracked with a lower confidence are ignored (filled from
their neighbours)."""

SUSTAIN_FRAMES = 3
"""A motion counts only when it lasts this many frames in a row (a one- or two-frame jump of
the tracker does not)."""

SMOOTH_FRAMES = 5
"""Window (frames, odd) of the running median over positions and rotations that removes
tracking spikes."""

GRASP_WEIGHT = 30.0
"""Weight of the samples around the grasp (from 0.1 s before the gripper closes to the carry's
start) and the release (from 0.1 s before the carry ends until the gripper is open) in the
spline fit, relative to 1 elsewhere: the fingers must close where the object is and let go
where it should rest."""


# --- motion ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class MotionSegment:
    """When the object moves in its track (frame indices on the track's clock, and seconds at
    ``fps``): ``onset`` the last frame at rest before the motion, ``stop`` the first frame at
    rest after it (the last frame when ``still_moving_at_end``; the last usable frame when
    ``lost_at_end``); ``travel_m`` the distance from the resting position at the start to the
    one at the end (m; the last usable position when ``lost_at_end``); ``lost_at_end`` the track's last usable frame lies more than
    ``sustain_frames`` before its end (the tracker lost the object, so where it comes to rest is
    unknown); ``visible_fraction`` of the frames the track is usable in."""

    onset: int
    stop: int
    onset_s: float
    stop_s: float
    travel_m: float
    still_moving_at_end: bool
    lost_at_end: bool
    visible_fraction: float


def _unwrap(rotvecs: F) -> F:
    """Rotation vectors ``(T, 3)`` made continuous along T: each replaced by the equivalent
    (same axis, angle + 2 pi m) nearest its predecessor."""
    out = rotvecs.copy()
    for n in range(1, out.shape[0]):
        out[n] = nearest_equivalent(out[n], out[n - 1])
    return out


GAP_SPEED_FRAMES = 3
"""Frames next to a gap in a track over which the object's speed is measured (see
:func:`_fill_gaps`)."""


def _fill_gaps(points: F, good: NDArray[np.int64]) -> F:
    """Positions ``(T, 3)`` with the frames between usable ones (indices ``good``) filled, the
    ends held. A gap from usable frame ``a`` to ``b`` is crossed at the speed the object has on
    the faster side of it (measured over :data:`GAP_SPEED_FRAMES` usable frames): when it moves
    faster after the gap, it rests at ``p_a`` and then accelerates evenly towards ``p_b``,
    reaching ``b`` at that speed (the motion began inside the gap, as when a hand covers the
    object at the grasp); when faster before, it brakes evenly from that speed at ``a`` to rest
    at ``p_b``; a gap too short for that is filled linearly."""
    T = points.shape[0]
    index = np.arange(T)
    out = np.stack([np.interp(index, good, points[good, k]) for k in range(3)], axis=1)
    k = GAP_SPEED_FRAMES
    for i in range(good.size - 1):
        a, b = int(good[i]), int(good[i + 1])
        if b - a < 2:
            continue
        length = float(np.linalg.norm(points[b] - points[a]))
        ahead = good[i + 1:i + 1 + k + 1]
        behind = good[max(i - k, 0):i + 1]
        v_after = float(np.linalg.norm(points[ahead[-1]] - points[b])) / max(int(ahead[-1]) - b, 1) if ahead.size > 1 else 0.0
        v_before = float(np.linalg.norm(points[a] - points[behind[0]])) / max(a - int(behind[0]), 1) if behind.size > 1 else 0.0
        speed = max(v_after, v_before)
        if length < 1e-9 or speed <= 0.0:
            continue
        # Accelerating evenly from rest to that speed (or braking from it) takes twice as long
        # as crossing at the speed: s(u) = u^2 on the way in, 1 - (1 - u)^2 on the way out.
        frames = 2.0 * length / speed
        if frames >= b - a:
            continue
        if v_after >= v_before:
            u = np.clip((index[a:b + 1] - (b - frames)) / frames, 0.0, 1.0)
            s = u * u
        else:
            u = np.clip((index[a:b + 1] - a) / frames, 0.0, 1.0)
            s = 1.0 - (1.0 - u) ** 2
        out[a:b + 1] = points[a] + s[:, None] * (points[b] - points[a])
    return out


def _smoothed(track: ObjectTrack, min_confidence: float, window: int) -> tuple[F, F, NDArray[np.bool_]]:
    """Positions ``(T, 3)`` and quaternions ``(T, 4)`` of the track with unusable frames filled
    (positions by :func:`_fill_gaps`, rotations from the nearest usable frame) and both passed through a
    running median of ``window`` frames (rotations as rotation vectors relative to the first
    usable frame's), and the usable mask ``(T,)``."""
    usable = track.visibility & (track.confidence >= min_confidence)
    if not np.any(usable):
        raise BadInputError(
            f"the track is never visible with confidence >= {min_confidence} ({track.num_frames} frames)",
            "the tracker lost the object in every frame: check the masks, or drop this video",
        )
    index = np.arange(track.num_frames)
    good = np.flatnonzero(usable)
    positions = _fill_gaps(track.poses_W[:, :3], good)
    after = good[np.clip(np.searchsorted(good, index), 0, good.size - 1)]
    before = good[np.clip(np.searchsorted(good, index) - 1, 0, good.size - 1)]
    nearest = np.where(np.abs(before - index) <= np.abs(after - index), before, after)
    quats = normalize_quat(track.poses_W[nearest, 3:])
    base = quats[good[0]]
    relative = _unwrap(rotvec_from_quat(quat_multiply(quat_conjugate(base)[None], quats)))
    relative = _running_median(relative, window)
    quats = normalize_quat(quat_multiply(base[None], quat_from_rotvec(relative)))
    return _running_median(positions, window), quats, usable


def _running_median(values: F, window: int) -> F:
    """Running median ``(T, k)`` over ``window`` frames (edges padded with the end values)."""
    half = max(int(window) // 2, 0)
    if half == 0:
        return values.copy()
    padded = np.concatenate([np.repeat(values[:1], half, axis=0), values, np.repeat(values[-1:], half, axis=0)])
    stacked = np.stack([padded[k:k + values.shape[0]] for k in range(2 * half + 1)])
    return np.median(stacked, axis=0)


def _first_sustained(moving: NDArray[np.bool_], sustain: int) -> int | None:
    """First index where ``moving`` holds for ``sustain`` frames in a row."""
    run = 0
    for i, m in enumerate(moving):
        run = run + 1 if m else 0
        if run >= sustain:
            return i - sustain + 1
    return None


REST_BAND_MIN_M = 0.002
"""Smallest deviation from the resting pose that still counts as rest when finding the onset
and the stop (m); with :data:`REST_BAND_MIN_RAD` (rad)."""

REST_BAND_MIN_RAD = 0.02


def _departure(distance: F, angle: F, threshold_m: float, threshold_rad: float, sustain: int) -> tuple[int, F] | None:
    """Where the pose first leaves its rest for good: the first index of ``sustain`` frames in
    a row beyond a threshold, and the mask ``(T,)`` of frames at rest by the measure whose
    threshold was crossed (the position's when it was). At rest means within a band of 3 times
    the median deviation before the departure (the tracker's noise), clipped to
    [:data:`REST_BAND_MIN_M`, half the threshold] (rotations: [:data:`REST_BAND_MIN_RAD`, half])."""
    by_position = distance > threshold_m
    first = _first_sustained(by_position | (angle > threshold_rad), sustain)
    if first is None:
        return None
    if np.any(by_position[first:first + sustain]):
        values, low, high = distance, REST_BAND_MIN_M, 0.5 * threshold_m
    else:
        values, low, high = angle, REST_BAND_MIN_RAD, 0.5 * threshold_rad
    band = float(np.clip(3.0 * np.median(values[:first]), low, high)) if first > 0 else high
    return first, values <= band


def detect_motion(
    track: ObjectTrack,
    fps: float,
    *,
    threshold_m: float = MOVE_THRESHOLD_M,
    threshold_rad: float = MOVE_THRESHOLD_RAD,
    min_confidence: float = MIN_CONFIDENCE,
    sustain_frames: int = SUSTAIN_FRAMES,
    smooth_frames: int = SMOOTH_FRAMES,
) -> MotionSegment:
    """When the tracked object starts and stops moving.

    Unusable frames (invisible, or ``confidence < min_confidence``) are filled from their
    neighbours and positions and rotations are median-filtered over ``smooth_frames``. The
    resting pose at the start is the median position of the first ``smooth_frames`` usable
    frames with the first usable orientation; the object *moves* once its position leaves it by
    more than ``threshold_m`` (m) or its orientation by more than ``threshold_rad`` (rad) for
    ``sustain_frames`` frames in a row; the onset is the last frame before that still at rest by
    the measure that crossed its threshold (the position's when it did): within 3 times the
    median deviation of the frames before (the tracker's noise), at least 2 mm (0.02 rad) and at
    most half the threshold. The stop is found the same
    way backwards from the resting pose at the end (the median of the last ``2 *
    smooth_frames`` usable frames); when the medians of the two halves of those frames lie more
    than ``threshold_m`` apart the object is still moving at the end and the stop is the last
    frame. A track lost before the end (see :class:`MotionSegment`) stops at its last usable
    frame. Raises :class:`BadInputError` when the track is never usable or never moves.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise BadInputError(f"detect_motion: fps must be > 0, got {fps}", "the video clock, e.g. 24 fps")
    if not (threshold_m > 0 and threshold_rad > 0 and sustain_frames >= 1 and smooth_frames >= 1):
        raise BadInputError("detect_motion: thresholds must be > 0 and frame counts >= 1",
                            f"defaults: {MOVE_THRESHOLD_M} m, {MOVE_THRESHOLD_RAD} rad, {SUSTAIN_FRAMES} and {SMOOTH_FRAMES} frames")
    positions, quats, usable = _smoothed(track, min_confidence, smooth_frames)
    good = np.flatnonzero(usable)
    T = track.num_frames
    lost = int(good[-1]) < T - 1 - sustain_frames
    end = int(good[-1]) + 1 if lost else T  # frames after a lost track's last usable one carry no information

    def deviation(rest_p: F, rest_q: F) -> tuple[F, F]:
        return np.linalg.norm(positions[:end] - rest_p, axis=1), quat_angle(quats[:end], rest_q[None])

    start_p = np.median(positions[good[:smooth_frames]], axis=0)
    d0, r0 = deviation(start_p, quats[good[0]])
    found = _departure(d0, r0, threshold_m, threshold_rad, sustain_frames)
    if found is None:
        raise BadInputError(
            f"the object never moves: it stays within {threshold_m} m and {threshold_rad} rad of where it starts "
            f"(largest displacement {float(d0.max()):.4f} m)",
            "this video shows no motion of the target to imitate: drop it or check the tracker",
        )
    first, at_rest = found
    rest0 = np.flatnonzero(at_rest[:first + 1])
    onset = int(rest0[-1]) if rest0.size else 0

    tail = good[-2 * smooth_frames:]
    end_p = np.median(positions[tail], axis=0)
    half = tail.size // 2
    drift = float(np.linalg.norm(np.median(positions[tail[:half]], axis=0) - np.median(positions[tail[half:]], axis=0))) if half else 0.0
    still_moving = not lost and drift > threshold_m
    if lost:
        stop = end - 1
    elif still_moving:
        stop = T - 1
    else:
        d1, r1 = deviation(end_p, quats[good[-1]])
        back = _departure(d1[::-1], r1[::-1], threshold_m, threshold_rad, sustain_frames)
        if back is None:
            stop = T - 1
        else:
            last_run, at_rest_back = back
            last = T - 1 - last_run
            after = np.flatnonzero(at_rest_back[::-1] & (np.arange(T) >= last))
            stop = int(after[0]) if after.size else T - 1
    stop = max(stop, onset + 1)
    return MotionSegment(
        onset=onset, stop=stop, onset_s=onset / fps, stop_s=stop / fps,
        travel_m=float(np.linalg.norm((positions[stop] if lost else end_p) - start_p)), still_moving_at_end=bool(still_moving),
        lost_at_end=bool(lost), visible_fraction=float(usable.mean()),
    )


# --- the seed -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SeedDiagnostics:
    """How good a seed is.

    ``ik_success`` every frame of the encoded (clipped) trajectory has an IK solution, with
    ``ik_error_m`` / ``ik_error_rad`` the worst errors; ``fit_error_m`` / ``fit_error_rad`` the
    largest distance between the fitted spline and the built TCP path, and
    ``grasp_fit_error_m`` that distance over the grasp (from the descent's end to the carry's
    start); ``clip_change`` the largest change clipping to the bounds made to an entry of the
    vector (m, rad or s); ``time_shift_s`` how much later than in the video the carry starts,
    ``carry_scale`` its speed-up (1 = the video's timing, < 1 faster); ``anchor_offset_m``
    the distance between the track's resting position and the object's scene position;
    ``grasp_reachable_along_path`` from :class:`~caster_core.grasps.GraspChoice`;
    ``release_gap_m`` the height of the object's lowest point at its final pose above the table
    or the top of the objects under it (their initial poses), the gap that decides whether to
    let go.
    """

    ik_success: bool
    ik_error_m: float
    ik_error_rad: float
    fit_error_m: float
    fit_error_rad: float
    grasp_fit_error_m: float
    clip_change: float
    time_shift_s: float
    carry_scale: float
    anchor_offset_m: float
    grasp_reachable_along_path: bool | None
    release_gap_m: float


@dataclass(frozen=True, eq=False)
class Seed:
    """An initial decision vector and how it was made.

    ``vector`` ``(D,)`` inside the parameterization's bounds; ``grasp`` the chosen grasp;
    ``tcp_path`` ``(T, 7)`` the TCP path ``X_WT`` that was fitted, at ``times_s`` ``(T,)``;
    ``grasp_time_s`` when the gripper starts closing, ``release_time_s`` when it starts
    opening (``inf``: never); ``motion`` the detected motion; ``plan`` the joint targets of
    ``vector`` (batch of one) through IK; ``diagnostics`` its quality figures.
    """

    vector: F
    grasp: GraspChoice
    tcp_path: F
    times_s: F
    grasp_time_s: float
    release_time_s: float
    motion: MotionSegment
    plan: JointPlan
    diagnostics: SeedDiagnostics

    def __post_init__(self) -> None:
        for name in ("vector", "tcp_path", "times_s"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)


def _profile(times: F, t0: float, t1: float) -> F:
    """Cosine progress ``(T,)`` from 0 (at or before ``t0``) to 1 (at or after ``t1``)."""
    if t1 <= t0:
        return (times >= t1).astype(np.float64)
    s = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def _blend(a: F, b: F, s: F) -> F:
    """Poses ``(T, 7)`` from ``a`` to ``b`` (each ``(7,)``) at progress ``s`` ``(T,)``: the
    straight line in position, the one-axis turn in orientation."""
    turn = rotvec_from_quat(quat_multiply(quat_conjugate(a[3:]), b[3:]))
    quats = quat_multiply(np.broadcast_to(a[3:], (s.size, 4)), quat_from_rotvec(s[:, None] * turn[None]))
    return np.concatenate([a[:3] + s[:, None] * (b[:3] - a[:3]), quats], axis=1)


def _at_times(positions: F, quats: F, frame_times: F) -> F:
    """Poses ``(N, 7)`` of a track (positions ``(T, 3)``, quaternions ``(T, 4)``) at fractional
    frame indices ``frame_times`` ``(N,)``: positions linear, orientations the nearer frame's
    turned the rest of the way towards the next one."""
    T = positions.shape[0]
    f = np.clip(frame_times, 0.0, T - 1.0)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, T - 1)
    a = (f - i0)[:, None]
    p = (1.0 - a) * positions[i0] + a * positions[i1]
    turn = rotvec_from_quat(quat_multiply(quat_conjugate(quats[i0]), quats[i1]))
    q = quat_multiply(quats[i0], quat_from_rotvec(a * turn))
    return np.concatenate([p, normalize_quat(q)], axis=1)


def _gap_below(scene: SceneSpec, object_name: str, X_WO: F, base_dir: Path | None) -> float:
    """Height (m) of the object's lowest point at ``X_WO`` above the highest of the table top
    and the tops of the other objects (at their initial poses) whose footprints overlap its
    own; negative when it sits inside something (a block in a basket)."""
    obj = scene.object(object_name)
    lower, upper = object_aabb(obj, pose_to_matrix(X_WO), base_dir)
    support = float(scene.table.height)
    poses = initial_poses(scene)
    for other in scene.objects:
        if other.name == object_name or (other.attached is not None and other.attached.parent == object_name):
            continue
        o_low, o_up = object_aabb(other, poses[other.name], base_dir)
        if np.all(o_low[:2] < upper[:2]) and np.all(lower[:2] < o_up[:2]) and o_low[2] < lower[2]:
            support = max(support, float(o_up[2]))
    return float(lower[2]) - support


def seed_from_track(
    track: ObjectTrack,
    scene: SceneSpec,
    object_name: str,
    parameterization: TrajectoryParameterization,
    kinematics: RobotKinematics,
    *,
    q_start: ArrayLike | None = None,
    grasp: GraspChoice | None = None,
    anchor_to_scene: bool = True,
    approach_m: float = 0.10,
    retreat_m: float = 0.10,
    min_approach_s: float = 0.8,
    max_tcp_speed_m_s: float = 0.5,
    descend_s: float = 0.5,
    settle_s: float = 0.1,
    retreat_s: float = 0.6,
    min_carry_scale: float = 0.6,
    release_gap_m: float = 0.03,
    threshold_m: float = MOVE_THRESHOLD_M,
    threshold_rad: float = MOVE_THRESHOLD_RAD,
    min_confidence: float = MIN_CONFIDENCE,
    base_dir: Path | None = None,
) -> Seed:
    """The initial decision vector that picks ``object_name`` and moves it as ``track`` shows.

    ``track`` is on the parameterization's clock (``num_frames`` frames at ``fps``); the robot
    starts at ``q_start`` (default: home) with its base at ``scene.robot.base_pose``. Steps: the
    motion (:func:`detect_motion` with ``threshold_m``, ``threshold_rad``, ``min_confidence``),
    the grasp (``grasp``, or :func:`~caster_core.grasps.choose_grasp` along the object's path
    from the onset on, with the parameterization's bounds), the TCP path of the module
    docstring, :func:`~caster_core.trajectory.fit_spline` with ``P`` control points (the samples
    of the grasp and the release weighted :data:`GRASP_WEIGHT`), ``encode`` and clipping into the bounds. The
    gripper closes at ``grasp_time_s`` and opens ``settle_s`` after the object stops, unless
    it is still moving at the end or it stops in the air (its lowest point more than
    ``release_gap_m`` above the table or the top of what lies under it: held still, as in a
    pour), then it never opens; a track lost before the end is let go at its last usable pose. Deterministic. Raises :class:`BadInputError` when the
    track does not fit the clock, is never visible, never moves, or leaves no time to carry it.
    """
    param = parameterization
    T, fps = param.num_frames, param.fps
    if track.num_frames != T:
        raise BadInputError(
            f"seed_from_track: the track has {track.num_frames} frames, the parameterization's clock {T}",
            "track the video on the task clock (num_frames frames at fps)",
        )
    for name, value in (("approach_m", approach_m), ("retreat_m", retreat_m), ("min_approach_s", min_approach_s),
                        ("descend_s", descend_s), ("settle_s", settle_s), ("retreat_s", retreat_s)):
        if not (math.isfinite(value) and value >= 0):
            raise BadInputError(f"seed_from_track: {name} must be finite and >= 0, got {value}", "see the defaults")
    if not (math.isfinite(release_gap_m) and release_gap_m >= 0):
        raise BadInputError(f"seed_from_track: release_gap_m must be >= 0, got {release_gap_m}", "e.g. 0.03 m")
    if not (math.isfinite(min_carry_scale) and 0 < min_carry_scale <= 1):
        raise BadInputError(f"seed_from_track: min_carry_scale must be in (0, 1], got {min_carry_scale}", "e.g. 0.6")
    if not (math.isfinite(max_tcp_speed_m_s) and max_tcp_speed_m_s > 0):
        raise BadInputError(f"seed_from_track: max_tcp_speed_m_s must be > 0, got {max_tcp_speed_m_s}", "e.g. 0.5 m/s")
    try:
        scene_pose = matrix_to_pose(initial_poses(scene)[object_name])
    except KeyError:
        raise BadInputError(f"seed_from_track: no object named '{object_name}' in the scene",
                            f"objects: {', '.join(scene.object_names())}") from None
    motion = detect_motion(track, fps, threshold_m=threshold_m, threshold_rad=threshold_rad, min_confidence=min_confidence)
    positions, quats, usable = _smoothed(track, min_confidence, SMOOTH_FRAMES)
    # The resting pose: the median position over the usable frames up to the onset.
    before = np.flatnonzero(usable[:motion.onset + 1])
    rest_p = np.median(positions[before], axis=0) if before.size else positions[motion.onset]
    rest = np.concatenate([rest_p, quats[motion.onset]])
    anchor_offset = float(np.linalg.norm(rest[:3] - scene_pose[:3]))
    # X'(t) = X(t) * inv(X_rest) * X_scene: the track's motion relative to its rest, applied to the scene pose.
    delta = compose_poses(invert_pose(rest), scene_pose)
    if anchor_to_scene:
        track_poses = compose_poses(np.concatenate([positions, quats], axis=1), delta[None])
    else:
        track_poses = np.concatenate([positions, quats], axis=1)
    # Before the onset the object rests at its resting pose, after the stop at its final one
    # (the median of the usable frames from the stop on), so the fingers close and open where
    # it rests, not where the rest band ends.
    after = np.flatnonzero(usable[motion.stop:]) + motion.stop
    if not (motion.still_moving_at_end or motion.lost_at_end) and after.size:
        final = np.concatenate([np.median(positions[after], axis=0), quats[after[-1]]])
        track_poses[motion.stop:] = compose_poses(final, delta)[None] if anchor_to_scene else final[None]
    X_WO_rest = scene_pose if anchor_to_scene else rest
    track_poses[:motion.onset + 1] = X_WO_rest[None]
    X_WO_path = np.concatenate([X_WO_rest[None], track_poses[motion.onset:motion.stop + 1]])

    X_WB = np.asarray(scene.robot.base_pose, dtype=np.float64)
    q0 = kinematics.home if q_start is None else np.asarray(q_start, dtype=np.float64)
    if grasp is None:
        grasp = choose_grasp(scene, object_name, X_WO_path, kinematics, parameterization=param, q_start=q0,
                             approach_m=approach_m, base_dir=base_dir)
    X_OT = grasp.X_OT
    X_WT_grasp = compose_poses(X_WO_rest, X_OT)
    approach_W = X_WT_grasp[:3] - grasp.X_WT_pregrasp[:3]
    norm = float(np.linalg.norm(approach_W))
    approach_dir = approach_W / norm if norm > 1e-9 else np.array([0.0, 0.0, -1.0])
    X_WT_pre = np.concatenate([X_WT_grasp[:3] - approach_m * approach_dir, X_WT_grasp[3:]])
    X_WT_home = compose_poses(X_WB, kinematics.tcp_pose(q0))

    # --- timing
    duration = param.duration_s
    ramp = param.gripper_ramp_s
    approach_s = max(min_approach_s, float(np.linalg.norm(X_WT_pre[:3] - X_WT_home[:3])) / max_tcp_speed_m_s)
    close_s = motion.onset_s - ramp - settle_s
    shift = max(0.0, approach_s + descend_s - close_s)
    close_s += shift
    carry_start = motion.onset_s + shift
    final_pose = _at_times(track_poses[:, :3], track_poses[:, 3:], np.array([float(motion.stop)]))[0]
    gap = _gap_below(scene, object_name, final_pose, base_dir)
    releases = not motion.still_moving_at_end and (gap <= release_gap_m or motion.lost_at_end)
    tail = settle_s + ramp + retreat_s if releases else 0.0
    # Keep the video's end time when the carry can catch up (at most 1 / min_carry_scale faster).
    carry_end = min(max(motion.stop_s, carry_start + min_carry_scale * (motion.stop_s - motion.onset_s)), duration - tail)
    if carry_end - carry_start < 2.0 / fps:
        raise BadInputError(
            f"seed_from_track: the object moves from {motion.onset_s:.2f} s to {motion.stop_s:.2f} s, which leaves no time "
            f"to approach ({approach_s + descend_s:.2f} s), carry and release it within {duration:.2f} s",
            "use a longer clock, or a video in which the object moves later",
        )
    scale = (carry_end - carry_start) / max(motion.stop_s - motion.onset_s, 1e-9)
    open_s = carry_end + settle_s if releases else math.inf

    # --- the path
    times = param.times_s
    path = _blend(X_WT_home, X_WT_pre, _profile(times, 0.0, approach_s))
    descend = times >= close_s - descend_s
    path[descend] = _blend(X_WT_pre, X_WT_grasp, _profile(times[descend], close_s - descend_s, close_s))
    carrying = times >= carry_start
    video_frames = motion.onset + (times[carrying] - carry_start) / scale * fps
    X_WO_carry = _at_times(track_poses[:, :3], track_poses[:, 3:], np.minimum(video_frames, motion.stop))
    path[carrying] = compose_poses(X_WO_carry, X_OT[None])
    if releases:
        X_WT_release = compose_poses(final_pose, X_OT)
        X_WT_retreat = np.concatenate([X_WT_release[:3] + np.array([0.0, 0.0, retreat_m]), X_WT_release[3:]])
        leaving = times >= open_s + ramp
        path[leaving] = _blend(X_WT_release, X_WT_retreat, _profile(times[leaving], open_s + ramp, open_s + ramp + retreat_s))

    # --- fit, encode, clip
    holding = (times >= close_s - 0.1) & (times <= carry_start)
    if releases:
        holding |= (times >= carry_end - 0.1) & (times <= open_s + ramp)
    weights = np.where(holding, GRASP_WEIGHT, 1.0)
    spline = fit_spline(path, times, param.num_control_points, duration_s=duration, weights=weights)
    schedule = GripperSchedule(close_s=close_s, open_s=open_s, ramp_s=ramp)
    raw = param.encode(spline, schedule)
    vector = param.bounds.clip(raw)
    fitted = param.tcp_paths(vector[None])[0]
    position_error = np.linalg.norm(fitted[:, :3] - path[:, :3], axis=1)
    rotation_error = quat_angle(fitted[:, 3:], path[:, 3:])
    grasp_window = (times >= close_s) & (times <= carry_start)
    plan = param.joint_targets(vector[None], kinematics, X_WB, q0)
    diagnostics = SeedDiagnostics(
        ik_success=bool(plan.ik_success[0]),
        ik_error_m=float(plan.ik_error_m[0]),
        ik_error_rad=float(plan.ik_error_rad[0]),
        fit_error_m=float(position_error.max()),
        fit_error_rad=float(rotation_error.max()),
        grasp_fit_error_m=float(position_error[grasp_window].max()) if np.any(grasp_window) else 0.0,
        clip_change=float(np.max(np.abs(vector - raw))),
        time_shift_s=float(shift),
        carry_scale=float(scale),
        anchor_offset_m=anchor_offset,
        grasp_reachable_along_path=grasp.reachable_along_path,
        release_gap_m=float(gap),
    )
    return Seed(
        vector=vector, grasp=grasp, tcp_path=path, times_s=times, grasp_time_s=float(close_s),
        release_time_s=float(open_s), motion=motion, plan=plan, diagnostics=diagnostics,
    )
