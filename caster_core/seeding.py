"""Seeding an optimization run from one video: object tracks -> the trajectory the video shows.

:func:`detect_motion` finds when an object starts and stops moving in its track;
:func:`seed_from_tracks` builds the robot's version of what the video shows: each object that
moves, in the order it starts moving, is carried (grasped with
:func:`caster_core.grasps.rank_grasps`, carried along its track, let go) or, for a part on a
hinge (a lid), pushed at its free edge with the fingers closed. The result, a :class:`Seed`, is
a TCP path sampled on the clock and a gripper schedule (one grasp per object); the decision
vector of a run is a smooth change of it (:class:`caster_core.residual.ResidualParameterization`,
:meth:`Seed.parameterization`) whose zero is the seed exactly.

The path of one object, on the clock (frame ``i`` at ``i / fps``), from where the hand is (home
for the first):

1. to the pre-grasp (``approach_m`` back along the approach from the grasp; for a push, back
   from the contact along the pushed face's normal) in ``approach_s`` (at least
   ``min_approach_s``, at most ``max_tcp_speed_m_s`` on average), then hold;
2. move in to the grasp in ``descend_s``, arriving at ``close_s``, when the gripper starts
   closing; hold while it closes (``gripper_ramp_s``) and settles (``settle_s``) (a push
   closes the gripper when its approach starts and arrives when the motion starts);
3. carry: ``X_WT(t) = X_WO(t) * X_OT`` while the object moves in the video (a push: the TCP
   follows the contact point with a fixed orientation);
4. hold for ``settle_s`` after the object stops, open (``open_s``), wait for the fingers
   (``gripper_ramp_s``), retreat ``retreat_m`` straight up in ``retreat_s``; an object that
   stops in the air (a pour held still) or still moves at the end is never let go unless
   another object follows, one the tracker lost before the end is let go where it was last
   seen.

Each move uses a cosine speed profile (zero speed at both ends); orientations turn about one
axis (``R_a exp(s log(R_a^T R_b))``). When an object moves too early in the video for steps 1-2,
its carry starts later (``time_shift_s``) and is played faster (``carry_scale`` < 1, down to
``min_carry_scale``) so that it still ends when the video's does; when it would end too late
for step 4 it is played faster still. By default each track is anchored to the scene: its
motion relative to its resting pose is applied to the object's scene pose, so the grasp closes
where the twin's object really is (``anchor_offset_m`` records how far the track's resting pose
was from it).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    matrix_to_quat,
    normalize_quat,
    pose_to_matrix,
    quat_angle,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    rotvec_from_quat,
    transform_points,
)
from caster_core.grasps import GraspChoice, rank_grasps
from caster_core.kinematics import RobotKinematics
from caster_core.residual import ResidualParameterization
from caster_core.scene import SceneSpec, initial_poses
from caster_core.shapes import object_aabb
from caster_core.trajectory import GripperSchedule, JointPlan, gripper_command, nearest_equivalent, plan_joint_targets
from caster_core.types import ObjectTrack

__all__ = [
    "MOVE_THRESHOLD_M",
    "MOVE_THRESHOLD_RAD",
    "MIN_CONFIDENCE",
    "MotionSegment",
    "StillTrackError",
    "Seed",
    "SeedDiagnostics",
    "SeedSegment",
    "detect_motion",
    "seed_from_tracks",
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

OUTLIER_FRAMES = 21
"""Window (usable frames, odd) of the running median a tracked position is compared with to
find the tracker's jumps (see :data:`OUTLIER_M`)."""

OUTLIER_M = 0.05
"""A tracked position this far (m) from the running median of :data:`OUTLIER_FRAMES` usable
positions is a jump of the tracker, not the object: a hand-carried object's path bends by a
centimetre or two within that second, while a tracker that latches onto the hand for a few
frames lands 10-20 cm away."""

SMOOTH_FRAMES = 5
"""Window (frames, odd) of the running median over positions and rotations that removes
tracking spikes."""


# --- motion ---------------------------------------------------------------------------------


class StillTrackError(BadInputError):
    """A track in which the object never moves (:func:`detect_motion`)."""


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


HiddenCarry = Callable[[F, F], float]
"""``over(p_a, p_b)``: the height (m, W) an object's origin must pass at to be carried from
``p_a`` to ``p_b`` ``(3,)`` over everything in between (see :func:`hidden_carry_height`)."""

HIDDEN_CARRY_CLEARANCE_M = 0.04
"""How far (m) an object carried while hidden passes above what stands between its ends, and
above its higher end."""

HIDDEN_CARRY_FRAMES = 36
"""A gap in a track at least this long (frames: 1.5 s at 24 fps) across which the object moved by
more than :data:`MOVE_THRESHOLD_M` was a carry hidden from the camera (by the hand, and what
stands around the object: a small block picked from between two glasses is seen again only
where it is put down): it is filled as a pick and place over what lies in between. A hand
covering an object only while it grasps it hides it for less."""


def _hidden_carry(a: F, b: F, count: int, apex: float) -> F:
    """Positions ``(count, 3)`` from ``a`` to ``b`` (exclusive of neither) of an object picked
    up and set down while hidden: at rest for the first and last fifth (a hand grasping and
    letting go), lifted straight up to ``apex`` (m) and lowered straight down over the next
    and the second-to-last 15 %, carried level in between (cosine profiles)."""
    u = np.linspace(0.0, 1.0, count)
    up = _profile(u, 0.2, 0.35)
    across = _profile(u, 0.35, 0.65)
    down = _profile(u, 0.65, 0.8)
    out = a[None] + across[:, None] * (b - a)[None]
    out[:, 2] = a[2] + up * (apex - a[2]) + down * (b[2] - apex)
    return out


def _fill_gaps(points: F, good: NDArray[np.int64], over: HiddenCarry | None = None) -> F:
    """Positions ``(T, 3)`` with the frames between usable ones (indices ``good``) filled, the
    ends held. A gap from usable frame ``a`` to ``b`` is crossed at the speed the object has on
    the faster side of it (measured over :data:`GAP_SPEED_FRAMES` usable frames): when it moves
    faster after the gap, it rests at ``p_a`` and then accelerates evenly towards ``p_b``,
    reaching ``b`` at that speed (the motion began inside the gap, as when a hand covers the
    object at the grasp); when faster before, it brakes evenly from that speed at ``a`` to rest
    at ``p_b``; a gap too short for that is filled linearly. With ``over``, a long gap across
    which the object moved (:data:`HIDDEN_CARRY_FRAMES`) is a pick and place hidden from the
    camera instead, lifted to ``over(p_a, p_b)`` (:func:`_hidden_carry`)."""
    T = points.shape[0]
    index = np.arange(T)
    out = np.stack([np.interp(index, good, points[good, k]) for k in range(3)], axis=1)
    k = GAP_SPEED_FRAMES
    for i in range(good.size - 1):
        a, b = int(good[i]), int(good[i + 1])
        if b - a < 2:
            continue
        length = float(np.linalg.norm(points[b] - points[a]))
        if over is not None and b - a >= HIDDEN_CARRY_FRAMES and length > MOVE_THRESHOLD_M:
            out[a:b + 1] = _hidden_carry(points[a], points[b], b - a + 1, over(points[a], points[b]))
            continue
        ahead = good[i + 1:i + 1 + k + 1]
        behind = good[max(i - k, 0):i + 1]
        v_after = float(np.linalg.norm(points[ahead[-1]] - points[b])) / max(int(ahead[-1]) - b, 1) if ahead.size > 1 else 0.0
        v_before = float(np.linalg.norm(points[a] - points[behind[0]])) / max(a - int(behind[0]), 1) if behind.size > 1 else 0.0
        speed = max(v_after, v_before)
        if length < 1e-9:
            continue
        # Accelerating evenly from rest to that speed (or braking from it) takes twice as long
        # as crossing at the speed: s(u) = u^2 on the way in, 1 - (1 - u)^2 on the way out.
        frames = 2.0 * length / speed if speed > 0.0 else math.inf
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


def _smoothed(track: ObjectTrack, min_confidence: float, window: int,
              over: HiddenCarry | None = None) -> tuple[F, F, NDArray[np.bool_]]:
    """Positions ``(T, 3)`` and quaternions ``(T, 4)`` of the track with unusable frames filled
    (positions by :func:`_fill_gaps`, rotations from the nearest usable frame) and both passed through a
    running median of ``window`` frames (rotations as rotation vectors relative to the first
    usable frame's), and the usable mask ``(T,)``. Unusable: invisible, below ``min_confidence``,
    or more than :data:`OUTLIER_M` from the running median of :data:`OUTLIER_FRAMES` usable
    positions (a tracker that jumps away for up to 10 frames; when that would be half the
    frames or more, none is dropped)."""
    usable = track.visibility & (track.confidence >= min_confidence)
    if not np.any(usable):
        raise BadInputError(
            f"the track is never visible with confidence >= {min_confidence} ({track.num_frames} frames)",
            "the tracker lost the object in every frame: check the masks, or drop this video",
        )
    good = np.flatnonzero(usable)
    if good.size > OUTLIER_FRAMES:  # a tracker that jumps away for a few frames: those frames are not the object
        points = track.poses_W[good, :3]
        jumped = np.linalg.norm(points - _running_median(points, OUTLIER_FRAMES), axis=1) > OUTLIER_M
        if jumped.sum() < 0.5 * good.size:
            usable[good[jumped]] = False
            good = good[~jumped]
    index = np.arange(track.num_frames)
    positions = _fill_gaps(track.poses_W[:, :3], good, over)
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
    hidden_carry: HiddenCarry | None = None,
) -> MotionSegment:
    """When the tracked object starts and stops moving.

    Unusable frames (invisible, ``confidence < min_confidence``, or a jump: see
    :func:`_smoothed`) are filled from their neighbours and positions and rotations are
    median-filtered over ``smooth_frames``. The resting pose at the start is the median
    position of the first ``smooth_frames`` usable frames with the first usable orientation;
    the object *moves* once its position leaves it by more than ``threshold_m`` (m) or its
    orientation by more than ``threshold_rad`` (rad) for ``sustain_frames`` frames in a row;
    the onset is the last frame before that still at rest by
    the measure that crossed its threshold (the position's when it did): within 3 times the
    median deviation of the frames before (the tracker's noise), at least 2 mm (0.02 rad) and at
    most half the threshold. The stop is found the same
    way backwards from the resting pose at the end (the median of the last ``2 *
    smooth_frames`` usable frames); when the medians of the two halves of those frames lie more
    than ``threshold_m`` apart the object is still moving at the end and the stop is the last
    frame. A track lost before the end (see :class:`MotionSegment`) stops at its last usable
    frame. ``hidden_carry`` fills a carry the camera did not see (:func:`_fill_gaps`). Raises
    :class:`BadInputError` when the track is never usable or never moves.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise BadInputError(f"detect_motion: fps must be > 0, got {fps}", "the video clock, e.g. 24 fps")
    if not (threshold_m > 0 and threshold_rad > 0 and sustain_frames >= 1 and smooth_frames >= 1):
        raise BadInputError("detect_motion: thresholds must be > 0 and frame counts >= 1",
                            f"defaults: {MOVE_THRESHOLD_M} m, {MOVE_THRESHOLD_RAD} rad, {SUSTAIN_FRAMES} and {SMOOTH_FRAMES} frames")
    positions, quats, usable = _smoothed(track, min_confidence, smooth_frames, hidden_carry)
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
        raise StillTrackError(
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


SegmentKind = Literal["carry", "push"]


@dataclass(frozen=True, eq=False)
class SeedSegment:
    """One object the seed handles, in the order the video shows them.

    ``kind`` ``"carry"`` (grasped, carried along its track, let go) or ``"push"`` (a part on a
    hinge: the closed fingers push its free edge along its track); ``grasp`` the chosen grasp
    of a carry (``None`` for a push), ``grasp_rank`` its place among the qualifying grasps
    (:func:`~caster_core.grasps.rank_grasps`, 0 = the best) of ``grasps_available``; ``X_OT`` ``(7,)`` the TCP in the object frame at first
    contact (the grasp, or the push's contact pose at the object's resting pose); ``motion``
    the object's detected motion; ``close_s`` / ``open_s`` the gripper schedule of this
    segment (s on the clock; ``inf`` = never opens); ``contact_s`` when the hand starts moving
    the object and ``end_s`` when it stops (the carry's end); ``time_shift_s`` how much later
    than in the video the motion starts, ``carry_scale`` its speed-up (1 = the video's
    timing); ``anchor_offset_m`` the distance between the track's resting position and the
    object's scene position; ``release_gap_m`` the height of the object's lowest point at its
    final pose above what lies under it, the gap that decides whether a carry lets go.
    """

    object: str
    kind: SegmentKind
    grasp: GraspChoice | None
    grasp_rank: int
    grasps_available: int
    X_OT: F
    motion: MotionSegment
    close_s: float
    open_s: float
    contact_s: float
    end_s: float
    time_shift_s: float
    carry_scale: float
    anchor_offset_m: float
    release_gap_m: float
    move_in_s: float = 0.0

    def __post_init__(self) -> None:
        value = np.array(self.X_OT, dtype=np.float64)
        value.setflags(write=False)
        object.__setattr__(self, "X_OT", value)

    @property
    def releases(self) -> bool:
        return math.isfinite(self.open_s)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible summary (times in s, ``open_s`` null for never)."""
        return {
            "object": self.object, "kind": self.kind,
            "grasp": None if self.grasp is None else self.grasp.candidate.kind,
            "grasp_part": None if self.grasp is None else self.grasp.candidate.part,
            "grasp_rank": self.grasp_rank, "grasps_available": self.grasps_available,
            "X_OT": [float(v) for v in self.X_OT], "close_s": self.close_s,
            "open_s": self.open_s if self.releases else None, "contact_s": self.contact_s, "end_s": self.end_s,
            "time_shift_s": self.time_shift_s, "carry_scale": self.carry_scale, "anchor_offset_m": self.anchor_offset_m,
            "release_gap_m": self.release_gap_m,
        }


@dataclass(frozen=True)
class SeedDiagnostics:
    """How well the arm follows a seed: ``ik_success`` every frame of the path has an IK
    solution, ``ik_error_m`` / ``ik_error_rad`` the worst errors along it."""

    ik_success: bool
    ik_error_m: float
    ik_error_rad: float


@dataclass(frozen=True, eq=False)
class Seed:
    """The trajectory a video shows, as the robot would do it.

    ``tcp_path`` ``(T, 7)`` the TCP path ``X_WT`` in W at ``times_s`` ``(T,)``; ``grasps`` the
    gripper schedule, one :class:`~caster_core.trajectory.GripperSchedule` per segment;
    ``segments`` what happens to each handled object; ``plan`` the joint targets of the path
    (a batch of one); ``diagnostics`` the IK figures. :meth:`parameterization` is the decision
    vector around it, whose zero is this seed exactly.
    """

    tcp_path: F
    times_s: F
    grasps: tuple[GripperSchedule, ...]
    segments: tuple[SeedSegment, ...]
    plan: JointPlan
    diagnostics: SeedDiagnostics

    def __post_init__(self) -> None:
        for name in ("tcp_path", "times_s"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def fps(self) -> float:
        return float(1.0 / (self.times_s[1] - self.times_s[0])) if self.times_s.size > 1 else 1.0

    @property
    def grasp_time_s(self) -> float:
        """When the gripper first starts closing."""
        return self.grasps[0].close_s

    @property
    def release_time_s(self) -> float:
        """When the gripper last starts opening (``inf``: it never does)."""
        return self.grasps[-1].open_s

    def gripper_command(self) -> F:
        """The gripper command ``(T,)`` in [0, 1] (1 = closed) on the clock."""
        return gripper_command(self.times_s, [[g.close_s for g in self.grasps]], [[g.open_s for g in self.grasps]],
                               self.grasps[0].ramp_s)[0]

    @property
    def grasp_windows_s(self) -> tuple[tuple[float, float], ...]:
        """Per segment, from when the hand starts moving in to the object until
        :data:`LIFT_HOLD_S` after it starts moving it (s): where the grasp happens."""
        return tuple((s.contact_s - s.move_in_s, s.contact_s + LIFT_HOLD_S) for s in self.segments)

    def parameterization(self, num_control_points: int, **ranges: float) -> ResidualParameterization:
        """The :class:`~caster_core.residual.ResidualParameterization` around this seed, its grasp
        windows kept exactly (``ranges``: ``position_range_m``, ``rotation_range_rad``,
        ``time_range_s``)."""
        return ResidualParameterization(seed_path=self.tcp_path, grasps=self.grasps, num_control_points=num_control_points,
                                        fps=self.fps, fixed_windows_s=self.grasp_windows_s, **ranges)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible summary of the segments and the IK."""
        d = self.diagnostics
        return {"segments": [s.to_dict() for s in self.segments], "ik_success": d.ik_success,
                "ik_error_m": d.ik_error_m, "ik_error_rad": d.ik_error_rad}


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


def _gap_below(scene: SceneSpec, object_name: str, X_WO: F, base_dir: Path | None,
               moved: Mapping[str, F] | None = None) -> float:
    """Height (m) of the object's lowest point at ``X_WO`` above the highest of the table top
    and the tops of the other objects whose footprints overlap its own (at their initial poses,
    or at ``moved[name]`` ``(7,)`` for those the video moved); negative when it sits inside
    something (a block in a basket)."""
    obj = scene.object(object_name)
    lower, upper = object_aabb(obj, pose_to_matrix(X_WO), base_dir)
    support = float(scene.table.height)
    poses = dict(initial_poses(scene))
    poses.update({name: pose_to_matrix(X) for name, X in (moved or {}).items()})
    for other in scene.objects:
        if other.name == object_name or (other.attached is not None and other.attached.parent == object_name):
            continue
        o_low, o_up = object_aabb(other, poses[other.name], base_dir)
        if np.all(o_low[:2] < upper[:2]) and np.all(lower[:2] < o_up[:2]) and o_low[2] < lower[2]:
            support = max(support, float(o_up[2]))
    return float(lower[2]) - support


@dataclass(frozen=True, eq=False)
class _Motion:
    """One object's track made ready for seeding: ``motion``, ``poses`` ``(T, 7)`` (anchored,
    at rest before the onset and after the stop), the resting pose ``rest`` and the ``final``
    pose ``(7,)``, ``anchor_offset_m``."""

    name: str
    motion: MotionSegment
    poses: F
    rest: F
    final: F
    anchor_offset_m: float


def hidden_carry_height(scene: SceneSpec, name: str, base_dir: Path | None = None,
                        clearance_m: float = HIDDEN_CARRY_CLEARANCE_M) -> HiddenCarry:
    """``over(p_a, p_b)`` for ``name``: the height of its origin at which its lowest point clears
    by ``clearance_m`` the tops of the objects (at their initial poses) whose footprints, grown
    by its own horizontal half extent, the straight line from ``p_a`` to ``p_b`` crosses, and is
    at least ``clearance_m`` above both ends."""
    obj = scene.object(name)
    poses = initial_poses(scene)
    lower, upper = object_aabb(obj, poses[name], base_dir)
    below = float(poses[name][2, 3] - lower[2])
    reach = 0.5 * float(np.max(upper[:2] - lower[:2]))
    skip = {name} | set(scene.all_particle_names()) | {
        o.name for o in scene.objects if o.attached is not None and o.attached.parent == name}
    boxes = [object_aabb(o, poses[o.name], base_dir) for o in scene.objects if o.name not in skip]

    def over(a: F, b: F) -> float:
        samples = a[None, :2] + np.linspace(0.0, 1.0, 50)[:, None] * (b - a)[None, :2]
        height = max(float(a[2]), float(b[2])) - below
        for low, high in boxes:
            crossed = np.all((samples >= low[:2] - reach) & (samples <= high[:2] + reach), axis=1)
            if crossed.any():
                height = max(height, float(high[2]))
        return height + clearance_m + below

    return over


def _prepare(track: ObjectTrack, scene: SceneSpec, name: str, fps: float, anchor_to_scene: bool, threshold_m: float,
             threshold_rad: float, min_confidence: float, base_dir: Path | None = None, until: int | None = None) -> _Motion:
    """The motion of ``name`` in ``track`` (:func:`detect_motion`), the track filled and
    smoothed, anchored to the scene (``X'(t) = X(t) inv(X_rest) X_scene``: its motion relative
    to its resting pose applied to the object's scene pose), at rest before the onset (the
    median of the usable positions up to it) and after the stop (the median from the stop on),
    so the fingers close and open where it rests, not where the rest band ends. With ``until``
    only the frames before it count (another object is moved from then on, and what the tracker
    says of this one afterwards, covered by the hand at work, is not its motion); the pose is
    held from there to the end."""
    T = track.num_frames
    if until is not None and 0 < until < T:
        held = track
        track = ObjectTrack(held.poses_W[:until], held.visibility[:until], held.confidence[:until])
    scene_pose = matrix_to_pose(initial_poses(scene)[name])
    over = hidden_carry_height(scene, name, base_dir)
    motion = detect_motion(track, fps, threshold_m=threshold_m, threshold_rad=threshold_rad, min_confidence=min_confidence,
                           hidden_carry=over)
    positions, quats, usable = _smoothed(track, min_confidence, SMOOTH_FRAMES, over)
    before = np.flatnonzero(usable[:motion.onset + 1])
    rest_p = np.median(positions[before], axis=0) if before.size else positions[motion.onset]
    rest = np.concatenate([rest_p, quats[motion.onset]])
    delta = compose_poses(invert_pose(rest), scene_pose)
    poses = np.concatenate([positions, quats], axis=1)
    if anchor_to_scene:
        poses = compose_poses(poses, delta[None])
    after = np.flatnonzero(usable[motion.stop:]) + motion.stop
    if not (motion.still_moving_at_end or motion.lost_at_end) and after.size:
        final = np.concatenate([np.median(positions[after], axis=0), quats[after[-1]]])
        poses[motion.stop:] = compose_poses(final, delta)[None] if anchor_to_scene else final[None]
    X_WO_rest = scene_pose if anchor_to_scene else rest
    poses[:motion.onset + 1] = X_WO_rest[None]
    poses = np.concatenate([poses, np.repeat(poses[-1:], T - poses.shape[0], axis=0)])
    final_pose = _at_times(poses[:, :3], poses[:, 3:], np.array([float(motion.stop)]))[0]
    return _Motion(name, motion, poses, X_WO_rest, final_pose, float(np.linalg.norm(rest[:3] - scene_pose[:3])))


LIFT_HOLD_S = 0.3
"""How long (s) after the hand starts moving an object the seed's path is kept exactly by the
decision vector (:meth:`Seed.grasp_windows_s`): the grasp and the start of the lift."""

PUSH_STANDOFF_M = 0.013
"""How far (m) the TCP of a pushing hand stays off the pushed face, along its normal: half the
closed fingers' depth across the push (17.5 mm) and 4 mm."""

PUSH_INSET_M = 0.015
"""How far (m) inside the free edge of a hinged part the fingers push, so they do not slip off it."""


def _push_contact(scene: SceneSpec, moving: _Motion, base_dir: Path | None) -> tuple[F, F, F]:
    """Where the closed fingers push a hinged part: the contact point ``c_O`` ``(3,)`` and the
    pushed face's outward normal ``n_O`` ``(3,)`` in the part's frame, and the TCP orientation
    ``(4,)`` in W (pointing down, the fingers side by side along the hinge axis).

    The contact is :data:`PUSH_INSET_M` inside the part's free edge (the side of its bounding box
    farthest from the hinge axis) on the face that meets the edge's motion at the onset."""
    obj = scene.object(moving.name)
    hinge = obj.attached
    assert hinge is not None
    poses = initial_poses(scene)
    X_WP = poses[hinge.parent]
    X_WO = pose_to_matrix(moving.rest)
    X_OW = np.linalg.inv(X_WO)
    axis_W = X_WP[:3, :3] @ hinge.axis_unit()
    anchor_W = X_WP[:3, :3] @ np.asarray(hinge.anchor, float) + X_WP[:3, 3]
    lower, upper = object_aabb(obj, np.eye(4), base_dir)
    centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    axis_O = X_OW[:3, :3] @ axis_W
    out = centre - (X_OW[:3, :3] @ anchor_W + X_OW[:3, 3])
    out -= axis_O * float(out @ axis_O)
    i_len = int(np.argmax(np.abs(out) / np.maximum(half, 1e-9) * (np.abs(out) > 1e-9)))
    edge = centre.copy()
    edge[i_len] += math.copysign(max(half[i_len] - PUSH_INSET_M, 0.0), out[i_len])
    # The edge's motion right after the onset, in W, and the face that meets it.
    i0 = moving.motion.onset
    i1 = min(i0 + SUSTAIN_FRAMES + SMOOTH_FRAMES, moving.poses.shape[0] - 1)
    e = [transform_points(moving.poses[i], edge[None])[0] for i in (i0, i1)]
    v = e[1] - e[0]
    if float(np.linalg.norm(v)) < 1e-9:
        v = transform_points(moving.final, edge[None])[0] - e[0]
    R_WO = X_WO[:3, :3]
    scores = [abs(float(R_WO[:, i] @ v)) if i != i_len else -1.0 for i in range(3)]
    i_n = int(np.argmax(scores))
    normal = np.zeros(3)
    normal[i_n] = -math.copysign(1.0, float(R_WO[:, i_n] @ v))
    contact = edge.copy()
    contact[i_n] = centre[i_n] + normal[i_n] * half[i_n]
    # Pointing down, closing along the hinge axis laid flat (or W's y when the axis is vertical).
    y = axis_W - axis_W[2] * np.array([0.0, 0.0, 1.0])
    y = y / np.linalg.norm(y) if np.linalg.norm(y) > 1e-6 else np.array([0.0, 1.0, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    R_WT = np.stack([np.cross(y, z), y, z], axis=1)
    return contact, normal, matrix_to_quat(R_WT)


def seed_from_tracks(
    tracks: Mapping[str, ObjectTrack],
    scene: SceneSpec,
    objects: Sequence[str],
    clock: Any,
    kinematics: RobotKinematics,
    *,
    q_start: ArrayLike | None = None,
    grasp_rank: Mapping[str, int] | None = None,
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
    gripper_ramp_s: float = 0.2,
    threshold_m: float = MOVE_THRESHOLD_M,
    threshold_rad: float = MOVE_THRESHOLD_RAD,
    min_confidence: float = MIN_CONFIDENCE,
    base_dir: Path | None = None,
) -> Seed:
    """The seed that does to ``objects`` what their ``tracks`` show (module docstring).

    ``clock`` has ``num_frames`` and ``fps`` (a task's ``clock``); every track is on it. The
    objects the tracks show moving are handled one after the other in the order they start
    moving (:func:`detect_motion` with ``threshold_m``, ``threshold_rad``, ``min_confidence``);
    an object whose track never moves is left alone. A free object is carried with the grasp
    ``grasp_rank.get(name, 0)`` of :func:`~caster_core.grasps.rank_grasps` along its path from
    the onset on (0: the best); a part on a hinge is pushed at its free edge (:func:`_push_contact`). A carried object
    is let go ``settle_s`` after it stops, unless it is still moving at the end or stops in
    the air (its lowest point more than ``release_gap_m`` above the table or the top of what lies
    under it: held still, as in a pour) while no other object follows; a track lost before the
    end is let go at its last usable pose. Deterministic. Raises :class:`BadInputError` when a
    track does not fit the clock, no object moves, or the motions leave no time to do them.
    """
    T, fps = int(clock.num_frames), float(clock.fps)
    for name, value in (("approach_m", approach_m), ("retreat_m", retreat_m), ("min_approach_s", min_approach_s),
                        ("descend_s", descend_s), ("settle_s", settle_s), ("retreat_s", retreat_s)):
        if not (math.isfinite(value) and value >= 0):
            raise BadInputError(f"seed_from_tracks: {name} must be finite and >= 0, got {value}", "see the defaults")
    if not (math.isfinite(release_gap_m) and release_gap_m >= 0):
        raise BadInputError(f"seed_from_tracks: release_gap_m must be >= 0, got {release_gap_m}", "e.g. 0.03 m")
    if not (math.isfinite(min_carry_scale) and 0 < min_carry_scale <= 1):
        raise BadInputError(f"seed_from_tracks: min_carry_scale must be in (0, 1], got {min_carry_scale}", "e.g. 0.6")
    if not (math.isfinite(max_tcp_speed_m_s) and max_tcp_speed_m_s > 0):
        raise BadInputError(f"seed_from_tracks: max_tcp_speed_m_s must be > 0, got {max_tcp_speed_m_s}", "e.g. 0.5 m/s")
    known = set(scene.object_names())
    moving: list[_Motion] = []
    still: list[str] = []
    for name in objects:
        if name not in known:
            raise BadInputError(f"seed_from_tracks: no object named '{name}' in the scene", f"objects: {', '.join(sorted(known))}")
        if name not in tracks:
            raise BadInputError(f"seed_from_tracks: no track of '{name}'", f"tracks: {', '.join(sorted(tracks)) or 'none'}")
        if tracks[name].num_frames != T:
            raise BadInputError(f"seed_from_tracks: the track of '{name}' has {tracks[name].num_frames} frames, the clock {T}",
                                "track the video on the task clock (num_frames frames at fps)")
        try:
            moving.append(_prepare(tracks[name], scene, name, fps, anchor_to_scene, threshold_m, threshold_rad, min_confidence,
                                   base_dir))
        except StillTrackError:
            still.append(name)
    if not moving:
        raise BadInputError(f"seed_from_tracks: no handled object moves in its track ({', '.join(still)})",
                            "this video shows no motion of the targets to imitate: drop it or check the tracker")
    moving.sort(key=lambda m: (m.motion.onset, m.name))
    for k in range(len(moving) - 1):  # one hand: an object's motion ends where the next one's starts
        cutoff = moving[k + 1].motion.onset
        if moving[k].motion.stop >= cutoff:
            with contextlib.suppress(StillTrackError):  # both start together: the whole track stands
                moving[k] = _prepare(tracks[moving[k].name], scene, moving[k].name, fps, anchor_to_scene, threshold_m,
                                     threshold_rad, min_confidence, base_dir, until=cutoff)

    X_WB = np.asarray(scene.robot.base_pose, dtype=np.float64)
    q0 = kinematics.home if q_start is None else np.asarray(q_start, dtype=np.float64)
    times = np.arange(T) / fps
    duration = (T - 1) / fps
    ramp = float(gripper_ramp_s)
    cursor_pose = compose_poses(X_WB, kinematics.tcp_pose(q0))
    cursor_s = 0.0
    path = np.repeat(cursor_pose[None], T, axis=0)
    segments: list[SeedSegment] = []
    schedules: list[GripperSchedule] = []
    for k, m in enumerate(moving):
        motion = m.motion
        followed = k < len(moving) - 1
        path_from_onset = np.concatenate([m.rest[None], m.poses[motion.onset:motion.stop + 1]])
        if scene.object(m.name).attached is None:
            kind: SegmentKind = "carry"
            ranked = rank_grasps(scene, m.name, path_from_onset, kinematics, q_start=q0, approach_m=approach_m,
                                 base_dir=base_dir)
            rank = int((grasp_rank or {}).get(m.name, 0))
            if not 0 <= rank < len(ranked):
                raise BadInputError(f"seed_from_tracks: grasp {rank} of '{m.name}' asked for, {len(ranked)} qualify",
                                    f"grasp_rank counts from 0 to {len(ranked) - 1}")
            grasp = ranked[rank]
            X_OT = grasp.X_OT

            def tcp_of(X_WO: F, X_OT: F = X_OT) -> F:
                return compose_poses(X_WO, np.broadcast_to(X_OT, X_WO.shape))

            contact_pose = tcp_of(m.rest[None])[0]
            axis = quat_to_matrix(contact_pose[3:])[:, 2]  # along the approach, into the object
            lead = ramp + settle_s
        else:
            kind, grasp, rank, ranked = "push", None, 0, ()
            c_O, n_O, R_push = _push_contact(scene, m, base_dir)
            target_O = c_O + PUSH_STANDOFF_M * n_O

            def tcp_of(X_WO: F, target_O: F = target_O, R_push: F = R_push) -> F:
                points = np.stack([transform_points(X, target_O[None])[0] for X in X_WO])
                return np.concatenate([points, np.broadcast_to(R_push, (X_WO.shape[0], 4))], axis=1)

            contact_pose = tcp_of(m.rest[None])[0]
            axis = -(quat_to_matrix(m.rest[3:]) @ n_O)  # into the pushed face
            X_OT = compose_poses(invert_pose(m.rest), contact_pose)
            lead = 0.0
        pre = np.concatenate([contact_pose[:3] - approach_m * axis, contact_pose[3:]])
        approach_s = max(min_approach_s, float(np.linalg.norm(pre[:3] - cursor_pose[:3])) / max_tcp_speed_m_s)
        arrive = motion.onset_s - lead
        shift = max(0.0, cursor_s + approach_s + descend_s - arrive)
        arrive += shift
        contact_s = motion.onset_s + shift
        gap = _gap_below(scene, m.name, m.final, base_dir, {o.name: o.final for o in moving[:k]})
        releases = kind == "push" or followed or (not motion.still_moving_at_end and (gap <= release_gap_m or motion.lost_at_end))
        tail = (retreat_s if kind == "push" else settle_s + ramp + retreat_s) if releases else 0.0
        end_s = min(max(motion.stop_s, contact_s + min_carry_scale * (motion.stop_s - motion.onset_s)), duration - tail)
        if end_s - contact_s < 2.0 / fps:
            raise BadInputError(
                f"seed_from_tracks: '{m.name}' moves from {motion.onset_s:.2f} s to {motion.stop_s:.2f} s, which leaves no time "
                f"to reach it ({cursor_s:.2f} s + {approach_s + descend_s:.2f} s), move it and let go within {duration:.2f} s",
                "use a longer clock, or a video in which the objects move later",
            )
        scale = (end_s - contact_s) / max(motion.stop_s - motion.onset_s, 1e-9)

        # The path, from the cursor on: approach, move in, carry or push, let go, retreat.
        later = times >= cursor_s
        path[later] = _blend(cursor_pose, pre, _profile(times[later], cursor_s, cursor_s + approach_s))
        moving_in = times >= arrive - descend_s
        path[moving_in] = _blend(pre, contact_pose, _profile(times[moving_in], arrive - descend_s, arrive))
        carrying = times >= contact_s
        frames = motion.onset + (times[carrying] - contact_s) / scale * fps
        path[carrying] = tcp_of(_at_times(m.poses[:, :3], m.poses[:, 3:], np.minimum(frames, motion.stop)))
        if kind == "carry":
            close_s, open_s = arrive, (end_s + settle_s if releases else math.inf)
            leave_s = open_s + ramp
        else:
            close_s, leave_s = cursor_s, end_s
            open_s = leave_s + retreat_s if followed else math.inf
        if releases:
            release_pose = tcp_of(m.final[None])[0]
            retreat_pose = np.concatenate([release_pose[:3] + np.array([0.0, 0.0, retreat_m]), release_pose[3:]])
            leaving = times >= leave_s
            path[leaving] = _blend(release_pose, retreat_pose, _profile(times[leaving], leave_s, leave_s + retreat_s))
            cursor_pose, cursor_s = retreat_pose, leave_s + retreat_s
        schedules.append(GripperSchedule(close_s=close_s, open_s=open_s, ramp_s=ramp))
        segments.append(SeedSegment(
            object=m.name, kind=kind, grasp=grasp, grasp_rank=rank, grasps_available=len(ranked), X_OT=X_OT, motion=motion,
            close_s=float(close_s), open_s=float(open_s), contact_s=float(contact_s), end_s=float(end_s),
            time_shift_s=float(shift), carry_scale=float(scale), anchor_offset_m=m.anchor_offset_m, release_gap_m=float(gap),
            move_in_s=float(contact_s - (arrive - descend_s)),
        ))
        if not releases:
            break  # held to the end: nothing can follow

    command = gripper_command(times, [[g.close_s for g in schedules]], [[g.open_s for g in schedules]], ramp)
    plan = plan_joint_targets(path[None], command, kinematics, X_WB, q0)
    diagnostics = SeedDiagnostics(ik_success=bool(plan.ik_success[0]), ik_error_m=float(plan.ik_error_m[0]),
                                  ik_error_rad=float(plan.ik_error_rad[0]))
    return Seed(tcp_path=path, times_s=times, grasps=tuple(schedules), segments=tuple(segments), plan=plan,
                diagnostics=diagnostics)
