"""The end-effector trajectory parameterization the optimizer searches over.

A candidate trajectory is an end-effector spline (:class:`EESpline`, ``P`` control poses of the
TCP frame ``T`` in the world frame ``W``) plus a gripper schedule (:class:`GripperSchedule`).
:class:`TrajectoryParameterization` flattens both into a decision vector ``(D,)`` with box
bounds and maps a batch of vectors through inverse kinematics to joint targets on the video
clock (:class:`JointPlan`). :func:`fit_spline` seeds it from an end-effector path and
:func:`retarget` makes that path from an object track and a grasp.

Spline (see :class:`EESpline`): a uniform cubic B-spline, control point ``k`` at time
``k * duration_s / (P - 1)``, with reflected ends so that the path starts at the first control
pose and ends at the last. Rotations are splined as rotation vectors relative to the first
control rotation. Poses are ``(..., 7)`` = ``[x, y, z, qw, qx, qy, qz]``, rotation vectors
axis * angle (rad); quaternion work goes through :mod:`caster_core.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    normalize_quat,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    rotvec_from_quat,
)
from caster_core.kinematics import RobotKinematics
from caster_core.types import Bounds

__all__ = [
    "EESpline",
    "GripperSchedule",
    "JointPlan",
    "Parameterization",
    "TrajectoryParameterization",
    "as_pose",
    "fit_spline",
    "grasp_transform",
    "gripper_command",
    "nearest_equivalent",
    "plan_joint_targets",
    "retarget",
    "spline_basis",
]

F = NDArray[np.float64]

TOP_DOWN_ROTVEC: tuple[float, float, float] = (math.pi, 0.0, 0.0)
"""Rotation vector of a TCP pointing straight down (its z axis along -z of W, its x axis along
+x of W): the Panda's home orientation."""


# --- rotation vectors ----------------------------------------------------------------------


def nearest_equivalent(rotvec: F, reference: F) -> F:
    """Among the rotation vectors equal as rotations to ``rotvec`` ``(..., 3)`` (the same axis,
    angle plus a multiple of 2 pi), the one closest to ``reference`` ``(..., 3)``."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    ref_norm = np.linalg.norm(reference, axis=-1, keepdims=True)
    tiny = angle < 1e-12
    # The identity's equivalents are 2 pi m along any axis: take the reference's.
    axis = np.where(tiny, reference / np.where(ref_norm < 1e-12, 1.0, ref_norm), rotvec / np.where(tiny, 1.0, angle))
    along = np.sum(reference * axis, axis=-1, keepdims=True)
    turns = np.round((along - angle) / (2.0 * np.pi))
    return axis * (angle + 2.0 * np.pi * turns)


def _relative_rotvecs(base_quat: F, quats: F) -> F:
    """Rotation vectors ``(..., N, 3)`` of ``base^-1 * q_n`` for quaternions ``(..., N, 4)``,
    unwrapped along N so that consecutive vectors are the nearest equivalents of each other
    (the first is the principal one, angle <= pi)."""
    rel = rotvec_from_quat(quat_multiply(quat_conjugate(base_quat)[..., None, :], quats))
    out = np.empty_like(rel)
    out[..., 0, :] = rel[..., 0, :]
    for n in range(1, rel.shape[-2]):
        out[..., n, :] = nearest_equivalent(rel[..., n, :], out[..., n - 1, :])
    return out


# --- the spline ----------------------------------------------------------------------------


def spline_basis(times_s: ArrayLike, num_control_points: int, duration_s: float) -> F:
    """Weights ``(T, P)`` of the ``P`` control points at ``times_s`` ``(T,)``: a spline value
    is ``basis @ control_values``.

    A uniform cubic B-spline with knots at the control times ``t_k = k * duration_s / (P - 1)``
    and phantom end points ``c_-1 = 2 c_0 - c_1``, ``c_P = 2 c_{P-1} - c_{P-2}``: the curve
    starts at ``c_0`` and ends at ``c_{P-1}`` with zero second derivative there, passes at
    ``t_k`` through ``(c_{k-1} + 4 c_k + c_{k+1}) / 6`` (so exactly through ``c_k`` where the
    neighbours are symmetric about it), is twice continuously differentiable, and every weight
    is >= 0 with rows summing to 1 (each value lies in the convex hull of at most four control
    points). Times outside ``[0, duration_s]`` hold the end values. ``P = 2`` is a straight
    line.
    """
    times = np.asarray(times_s, dtype=np.float64)
    P = int(num_control_points)
    if times.ndim != 1 or not np.all(np.isfinite(times)):
        raise BadInputError(f"times_s must be finite (T,) seconds, got shape {times.shape}", "pass a 1-D array of times")
    if P < 2:
        raise BadInputError(f"num_control_points must be >= 2, got {P}", "a spline needs at least its two end points")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise BadInputError(f"duration_s must be > 0, got {duration_s}", "the spline spans [0, duration_s]")
    x = np.clip(times, 0.0, duration_s) * ((P - 1) / duration_s)
    segment = np.minimum(np.floor(x), P - 2).astype(np.int64)
    u = x - segment
    u2, u3 = u * u, u * u * u
    weights = np.stack([(1 - u) ** 3, 3 * u3 - 6 * u2 + 4, -3 * u3 + 3 * u2 + 3 * u + 1, u3], axis=-1) / 6.0
    # Extended control points c_-1 .. c_P (P + 2 of them), then fold the phantoms back.
    extended = np.zeros((times.shape[0], P + 2))
    rows = np.arange(times.shape[0])
    for j in range(4):
        np.add.at(extended, (rows, segment + j), weights[:, j])
    basis = extended[:, 1:-1].copy()
    basis[:, 0] += 2.0 * extended[:, 0]
    basis[:, 1] -= extended[:, 0]
    basis[:, P - 1] += 2.0 * extended[:, P + 1]
    basis[:, P - 2] -= extended[:, P + 1]
    return basis


def _sample(control_points: F, basis: F) -> F:
    """TCP poses ``(B, T, 7)`` from control points ``(B, P, 6)`` and a basis ``(T, P)``."""
    base = quat_from_rotvec(control_points[:, 0, 3:])
    rel = _relative_rotvecs(base, quat_from_rotvec(control_points[:, :, 3:]))
    positions = np.einsum("tp,bpi->bti", basis, control_points[:, :, :3])
    rotations = quat_multiply(base[:, None, :], quat_from_rotvec(np.einsum("tp,bpi->bti", basis, rel)))
    return np.concatenate([positions, rotations / np.linalg.norm(rotations, axis=-1, keepdims=True)], axis=-1)


@dataclass(frozen=True, eq=False)
class EESpline:
    """An end-effector path: ``P`` control poses of the TCP in the world frame over
    ``[0, duration_s]``.

    ``control_points`` ``(P, 6)`` = ``[x, y, z, rx, ry, rz]``: position (m) and rotation
    vector (rad) of ``X_WT``; control point ``k`` belongs to time ``k * duration_s / (P - 1)``
    (:attr:`control_times_s`).

    Positions follow the cubic B-spline of :func:`spline_basis`: the path starts and ends
    exactly at the first and last control points and passes near the others, is C2-smooth, and
    stays inside any box that holds the control points.

    Rotations: with ``R_0`` the first control rotation, each control rotation ``R_k`` becomes
    the rotation vector ``s_k`` of ``R_0^T R_k`` (``s_0 = 0``; each ``s_k`` the equivalent
    nearest ``s_{k-1}``), the same B-spline interpolates ``s(t)``, and the path's rotation is
    ``R_0 exp(s(t))``. Why: splining absolute rotation vectors breaks where they wrap (at an
    angle of pi, which is exactly where a top-down TCP sits), and spherical schemes (squad) are
    not linear in the control values, which :func:`fit_spline` needs. Relative vectors are
    small for tabletop motions, smooth in the control points, and independent of which of the
    equivalent rotation vectors a control point was written with. The path is continuous as
    long as consecutive control rotations differ by less than pi.
    """

    control_points: F
    duration_s: float

    def __post_init__(self) -> None:
        points = np.array(self.control_points, dtype=np.float64, copy=True)
        if points.ndim != 2 or points.shape[1] != 6 or points.shape[0] < 2:
            raise BadInputError(f"control_points must be (P, 6) with P >= 2, got shape {points.shape}",
                                "one [x, y, z, rx, ry, rz] row per control point")
        if not np.all(np.isfinite(points)):
            raise BadInputError("control_points has NaN or infinite values", "pass finite positions and rotation vectors")
        duration = float(self.duration_s)
        if not (math.isfinite(duration) and duration > 0):
            raise BadInputError(f"duration_s must be > 0 and finite, got {self.duration_s}", "the spline spans [0, duration_s]")
        points.setflags(write=False)
        object.__setattr__(self, "control_points", points)
        object.__setattr__(self, "duration_s", duration)

    @classmethod
    def from_poses(cls, X_WT: ArrayLike, duration_s: float) -> EESpline:
        """A spline whose control poses are ``X_WT`` ``(P, 7)``."""
        poses = np.asarray(X_WT, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 7:
            raise BadInputError(f"X_WT must be (P, 7) poses, got shape {poses.shape}", "one [x, y, z, qw, qx, qy, qz] row per control point")
        rotvecs = rotvec_from_quat(poses[:, 3:])
        for k in range(1, rotvecs.shape[0]):
            rotvecs[k] = nearest_equivalent(rotvecs[k], rotvecs[k - 1])
        return cls(np.concatenate([poses[:, :3], rotvecs], axis=1), duration_s)

    @property
    def num_control_points(self) -> int:
        return int(self.control_points.shape[0])

    @property
    def control_times_s(self) -> F:
        """Times ``(P,)`` the control points belong to, uniform over ``[0, duration_s]``."""
        return np.linspace(0.0, self.duration_s, self.num_control_points)

    @property
    def control_poses(self) -> F:
        """The control points as poses ``X_WT`` ``(P, 7)``."""
        return np.concatenate([self.control_points[:, :3], quat_from_rotvec(self.control_points[:, 3:])], axis=1)

    def sample(self, times_s: ArrayLike) -> F:
        """``X_WT`` ``(T, 7)`` at ``times_s`` ``(T,)`` seconds; times outside ``[0, duration_s]``
        hold the end poses. Quaternions are continuous in time (their sign is not forced)."""
        basis = spline_basis(times_s, self.num_control_points, self.duration_s)
        return _sample(self.control_points[None], basis)[0]


def fit_spline(
    X_WT: ArrayLike,
    times_s: ArrayLike,
    num_control_points: int,
    *,
    duration_s: float | None = None,
    weights: ArrayLike | None = None,
) -> EESpline:
    """The :class:`EESpline` with ``num_control_points`` control points closest in the least
    squares sense to a TCP path ``X_WT`` ``(T, 7)`` sampled at ``times_s`` ``(T,)``.

    ``duration_s`` defaults to the last time; ``weights`` ``(T,)`` >= 0 (e.g. a track's
    confidence, 0 where invisible) weigh the samples. Positions are a linear least-squares fit.
    Rotations are fitted as rotation vectors relative to a base rotation (the first control
    rotation, which the spline uses the same way): starting from the first sample's rotation,
    the base is moved to the fitted first control rotation and the fit repeated until they
    agree (a few rounds). Fitting a spline's own samples gives back its control poses. The
    smooth 5 s path of tests/test_trajectory.py (swings of 0.1-0.15 m, turning up to 0.8 rad)
    is matched within 1.3 mm and 0.7 mrad by 12 control points, 0.6 mm and 0.4 mrad by 16.
    """
    poses = np.asarray(X_WT, dtype=np.float64)
    times = np.asarray(times_s, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 7 or times.shape != poses.shape[:1]:
        raise BadInputError(f"X_WT must be (T, 7) with times_s (T,), got {poses.shape} and {times.shape}",
                            "one pose per sample time")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(times))):
        raise BadInputError("X_WT or times_s has NaN or infinite values", "drop or fill the missing samples first")
    duration = float(times[-1]) if duration_s is None else float(duration_s)
    w = np.ones(times.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != times.shape or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise BadInputError(f"weights must be (T,) finite and >= 0, got shape {w.shape}", "one weight per sample, 0 to ignore it")
    basis = spline_basis(times, num_control_points, duration)
    root_w = np.sqrt(w)[:, None]
    A = basis * root_w
    if np.linalg.matrix_rank(A) < int(num_control_points):
        raise BadInputError(
            f"fit_spline: {int(np.count_nonzero(w))} weighted samples cannot fix {num_control_points} control points",
            "use fewer control points or samples spread over the whole duration",
        )

    def solve(values: F) -> F:
        return np.linalg.lstsq(A, values * root_w, rcond=None)[0]

    positions = solve(poses[:, :3])
    quats = normalize_quat(poses[:, 3:])
    base = quats[int(np.argmax(w > 0))]
    for _ in range(8):
        rel = solve(_relative_rotvecs(base, quats))
        control_quats = quat_multiply(base[None], quat_from_rotvec(rel))
        if np.linalg.norm(rel[0]) < 1e-12:
            break
        base = normalize_quat(control_quats[0])
    rotvecs = rotvec_from_quat(control_quats)
    for k in range(1, rotvecs.shape[0]):
        rotvecs[k] = nearest_equivalent(rotvecs[k], rotvecs[k - 1])
    return EESpline(np.concatenate([positions, rotvecs], axis=1), duration)


# --- the gripper ---------------------------------------------------------------------------


@dataclass(frozen=True)
class GripperSchedule:
    """When the gripper closes and reopens.

    ``close_s``: the gripper starts closing (``math.inf``: never); ``open_s``: it starts opening
    again (``math.inf``: never reopens); ``ramp_s``: each change takes this long, linearly.
    The command is ``ramp(t - close_s) * (1 - ramp(t - open_s))`` with
    ``ramp(x) = clip(x / ramp_s, 0, 1)``: 0 = open, 1 = closed, closed on
    ``[close_s + ramp_s, open_s]``; an ``open_s`` at or before ``close_s`` never fully closes.
    The formula is continuous in both times, which keeps the optimizer's landscape smooth.
    """

    close_s: float
    open_s: float = math.inf
    ramp_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("close_s", "open_s"):
            value = float(getattr(self, name))
            if math.isnan(value) or value == -math.inf:
                raise BadInputError(f"GripperSchedule.{name} must be a time in s or inf, got {value}",
                                    "use math.inf for 'never'")
            object.__setattr__(self, name, value)
        ramp = float(self.ramp_s)
        if not (math.isfinite(ramp) and ramp > 0):
            raise BadInputError(f"GripperSchedule.ramp_s must be > 0 and finite, got {self.ramp_s}", "a short time such as 0.2 s")
        object.__setattr__(self, "ramp_s", ramp)

    def command(self, times_s: ArrayLike) -> F:
        """Gripper command ``(T,)`` in [0, 1] (1 = closed) at ``times_s`` ``(T,)`` seconds."""
        times = np.asarray(times_s, dtype=np.float64)
        return gripper_command(times, [[self.close_s]], [[self.open_s]], self.ramp_s)[0]


def gripper_command(times_s: ArrayLike, close_s: ArrayLike, open_s: ArrayLike, ramp_s: float) -> F:
    """Gripper commands ``(B, T)`` in [0, 1] (1 = closed) at ``times_s`` ``(T,)`` for ``E``
    grasps per row, ``close_s`` and ``open_s`` ``(B, E)`` (s; ``inf`` = never): the sum over the
    grasps of :meth:`GripperSchedule.command`, clipped to 1 where two overlap."""
    times = np.asarray(times_s, dtype=np.float64)[None, None, :]
    close = np.asarray(close_s, dtype=np.float64)[..., None]
    open_ = np.asarray(open_s, dtype=np.float64)[..., None]
    with np.errstate(invalid="ignore"):
        closing = np.clip((times - close) / ramp_s, 0.0, 1.0)
        opening = np.clip((times - open_) / ramp_s, 0.0, 1.0)
    return np.clip(np.sum(closing * (1.0 - opening), axis=1), 0.0, 1.0)


# --- object tracks and grasps --------------------------------------------------------------


def as_pose(X: ArrayLike, name: str) -> F:
    """One pose ``(7,)`` with a unit quaternion from a ``(7,)`` pose or a 4x4 matrix; a
    :class:`BadInputError` naming ``name`` otherwise."""
    X = np.asarray(X, dtype=np.float64)
    if X.shape == (4, 4):
        X = matrix_to_pose(X)
    if X.shape != (7,) or not np.all(np.isfinite(X)) or np.linalg.norm(X[3:]) < 1e-9:
        raise BadInputError(f"{name} must be one finite pose (7,) or 4x4 matrix, got shape {X.shape}",
                            "[x, y, z, qw, qx, qy, qz] with a non-zero quaternion")
    return np.concatenate([X[:3], X[3:] / np.linalg.norm(X[3:])])


def retarget(X_WO: ArrayLike, X_OT: ArrayLike) -> F:
    """The TCP path ``X_WT = X_WO * X_OT`` ``(T, 7)`` that carries an object along its track
    ``X_WO`` ``(T, 7)`` when it is held with the grasp ``X_OT`` (TCP in the object frame,
    ``(7,)`` or 4x4)."""
    track = np.asarray(X_WO, dtype=np.float64)
    if track.ndim != 2 or track.shape[1] != 7 or not np.all(np.isfinite(track)):
        raise BadInputError(f"X_WO must be a finite (T, 7) track, got shape {track.shape}", "one object pose per frame")
    return compose_poses(track, as_pose(X_OT, "X_OT")[None])


def grasp_transform(X_WO: ArrayLike, X_WT: ArrayLike) -> F:
    """The grasp ``X_OT = inv(X_WO) * X_WT`` ``(7,)``: where the TCP is in the object frame,
    from one object pose and one TCP pose (each ``(7,)`` or 4x4) at the same instant."""
    return compose_poses(invert_pose(as_pose(X_WO, "X_WO")), as_pose(X_WT, "X_WT"))


# --- the decision vector -------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class JointPlan:
    """Joint targets for a batch of ``B`` candidate trajectories on the video clock (``T`` frames).

    ``joint_targets`` ``(B, T, J)`` rad (within the joint limits); ``gripper_targets``
    ``(B, T)`` in [0, 1] (1 = closed); ``tcp_targets`` ``(B, T, 7)`` the TCP poses ``X_WT``
    asked for; ``ik_success`` ``bool (B,)`` every waypoint solved; ``ik_error_m`` and
    ``ik_error_rad`` ``(B,)`` the worst position and rotation error along each path.
    """

    joint_targets: F
    gripper_targets: F
    tcp_targets: F
    ik_success: NDArray[np.bool_]
    ik_error_m: F
    ik_error_rad: F

    def __post_init__(self) -> None:
        q = np.array(self.joint_targets, dtype=np.float64)
        if q.ndim != 3:
            raise ValueError(f"joint_targets must be (B, T, J), got {q.shape}")
        B, T = q.shape[:2]
        shapes = {"gripper_targets": (B, T), "tcp_targets": (B, T, 7), "ik_success": (B,), "ik_error_m": (B,), "ik_error_rad": (B,)}
        for name, shape in [("joint_targets", q.shape), *shapes.items()]:
            value = np.array(getattr(self, name), dtype=np.bool_ if name == "ik_success" else np.float64)
            if value.shape != shape:
                raise ValueError(f"JointPlan.{name} must be {shape}, got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def batch_size(self) -> int:
        return int(self.joint_targets.shape[0])


class Parameterization(Protocol):
    """What :class:`caster_core.twin_problem.TwinProblem` needs of a decision vector's layout:
    its size ``dimension`` and box ``bounds``, the clock (``num_frames`` at ``fps``) and the map
    of vectors ``(B, D)`` to joint targets. :class:`TrajectoryParameterization` (absolute
    control points) and :class:`caster_core.residual.ResidualParameterization` (changes of a
    seed) are the two."""

    @property
    def dimension(self) -> int: ...

    @property
    def bounds(self) -> Bounds: ...

    @property
    def num_frames(self) -> int: ...

    @property
    def fps(self) -> float: ...

    def joint_targets(self, vectors: ArrayLike, kinematics: RobotKinematics, X_WB: ArrayLike, q_start: ArrayLike,
                      **ik_options: Any) -> JointPlan: ...


def _triple(value: ArrayLike, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise BadInputError(f"TrajectoryParameterization.{name} must be 3 finite numbers, got {value!r}", "[x, y, z]")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _pair(value: ArrayLike, name: str) -> tuple[float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or arr[0] > arr[1]:
        raise BadInputError(f"TrajectoryParameterization.{name} must be finite (low, high) with low <= high, got {value!r}",
                            "times in seconds on the video clock")
    return (float(arr[0]), float(arr[1]))


@dataclass(frozen=True)
class TrajectoryParameterization:
    """The decision vector of a trajectory, its bounds, and its map to joint targets.

    Layout, ``D = 6 P + 2``: control point ``k`` (``k = 0 .. P-1``) fills entries
    ``6k .. 6k+5`` = ``[x, y, z, rho_x, rho_y, rho_z]``, then ``close_s``, ``open_s`` of the
    gripper. ``x, y, z`` is the TCP position in W (m); ``rho`` the rotation vector (rad) of
    the control rotation relative to ``rotation_reference`` and in world axes:
    ``R_WT,k = exp(rho_k) R_ref``. With the default reference (identity) ``rho`` is the
    rotation vector of ``X_WT`` itself; with :data:`TOP_DOWN_ROTVEC` (as :meth:`over_table`
    sets) ``rho = 0`` points the TCP down and ``rho_z`` turns it about the vertical, so box
    bounds on ``rho`` read as tilt and yaw limits.

    Bounds: every control position within ``position_lower .. position_upper`` (W, m; the
    spline then stays in that box too), every ``rho`` within ``rotation_lower ..
    rotation_upper`` (rad), ``close_s`` within ``close_bounds_s`` and ``open_s`` within
    ``open_bounds_s``. The clock is ``num_frames`` at ``fps``: samples at ``t = i / fps``,
    the spline spanning ``duration_s = (num_frames - 1) / fps``.
    """

    num_control_points: int
    position_lower: tuple[float, float, float]
    position_upper: tuple[float, float, float]
    rotation_lower: tuple[float, float, float]
    rotation_upper: tuple[float, float, float]
    rotation_reference: tuple[float, float, float] = (0.0, 0.0, 0.0)
    num_frames: int = 121
    fps: float = 24.0
    close_bounds_s: tuple[float, float] | None = None
    open_bounds_s: tuple[float, float] | None = None
    gripper_ramp_s: float = 0.2
    _basis: F = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        P = self.num_control_points
        if not isinstance(P, int | np.integer) or P < 2:
            raise BadInputError(f"TrajectoryParameterization.num_control_points must be an integer >= 2, got {P!r}",
                                "a dozen is typical for a 5 s clip")
        if not isinstance(self.num_frames, int | np.integer) or self.num_frames < 2:
            raise BadInputError(f"TrajectoryParameterization.num_frames must be an integer >= 2, got {self.num_frames!r}",
                                "the video clock, e.g. 121 frames")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise BadInputError(f"TrajectoryParameterization.fps must be > 0, got {self.fps!r}", "the video clock, e.g. 24 fps")
        if not (math.isfinite(self.gripper_ramp_s) and self.gripper_ramp_s > 0):
            raise BadInputError(f"TrajectoryParameterization.gripper_ramp_s must be > 0, got {self.gripper_ramp_s!r}", "e.g. 0.2 s")
        set_ = object.__setattr__
        set_(self, "num_control_points", int(P))
        set_(self, "num_frames", int(self.num_frames))
        set_(self, "fps", float(self.fps))
        set_(self, "gripper_ramp_s", float(self.gripper_ramp_s))
        for name in ("position_lower", "position_upper", "rotation_lower", "rotation_upper", "rotation_reference"):
            set_(self, name, _triple(getattr(self, name), name))
        for low, high in (("position_lower", "position_upper"), ("rotation_lower", "rotation_upper")):
            if any(a > b for a, b in zip(getattr(self, low), getattr(self, high))):
                raise BadInputError(f"TrajectoryParameterization.{low} exceeds {high}", "each lower bound must be <= its upper bound")
        span = (0.0, self.duration_s)
        set_(self, "close_bounds_s", _pair(span if self.close_bounds_s is None else self.close_bounds_s, "close_bounds_s"))
        set_(self, "open_bounds_s", _pair(span if self.open_bounds_s is None else self.open_bounds_s, "open_bounds_s"))
        set_(self, "_basis", spline_basis(self.times_s, self.num_control_points, self.duration_s))
        self._basis.setflags(write=False)

    @classmethod
    def over_table(
        cls,
        num_control_points: int,
        *,
        table_center_xy: tuple[float, float],
        table_size_xy: tuple[float, float],
        table_height_m: float = 0.0,
        height_range_m: tuple[float, float] = (0.0, 0.6),
        margin_m: float = 0.0,
        tilt_rad: float = 0.5,
        yaw_rad: float = math.pi / 2,
        num_frames: int = 121,
        fps: float = 24.0,
        close_bounds_s: tuple[float, float] | None = None,
        open_bounds_s: tuple[float, float] | None = None,
    ) -> TrajectoryParameterization:
        """Bounds for tabletop work: positions over the table top (``table_center_xy`` and
        ``table_size_xy`` in W, grown by ``margin_m``) between ``height_range_m`` above the top
        at ``table_height_m``; rotations within ``tilt_rad`` (about x and y of W) and
        ``yaw_rad`` (about z) of a TCP pointing down. With a scene:
        ``over_table(P, table_center_xy=scene.table.center, table_size_xy=scene.table.size,
        table_height_m=scene.table.height)``."""
        cx, cy = (float(v) for v in table_center_xy)
        sx, sy = (0.5 * float(v) + float(margin_m) for v in table_size_xy)
        low, high = (float(table_height_m) + float(v) for v in height_range_m)
        return cls(
            num_control_points=num_control_points,
            position_lower=(cx - sx, cy - sy, low),
            position_upper=(cx + sx, cy + sy, high),
            rotation_lower=(-tilt_rad, -tilt_rad, -yaw_rad),
            rotation_upper=(tilt_rad, tilt_rad, yaw_rad),
            rotation_reference=TOP_DOWN_ROTVEC,
            num_frames=num_frames,
            fps=fps,
            close_bounds_s=close_bounds_s,
            open_bounds_s=open_bounds_s,
        )

    # --- the clock and the layout --------------------------------------------------------

    @property
    def duration_s(self) -> float:
        """``(num_frames - 1) / fps``: the time of the last frame."""
        return (self.num_frames - 1) / self.fps

    @property
    def times_s(self) -> F:
        """Frame times ``(T,)`` = ``arange(num_frames) / fps``."""
        return np.arange(self.num_frames) / self.fps

    @property
    def dimension(self) -> int:
        """``D = 6 P + 2``."""
        return 6 * self.num_control_points + 2

    @property
    def bounds(self) -> Bounds:
        """Box bounds ``(D,)`` in the layout of the class docstring."""
        point_lower = np.concatenate([self.position_lower, self.rotation_lower])
        point_upper = np.concatenate([self.position_upper, self.rotation_upper])
        P = self.num_control_points
        lower = np.concatenate([np.tile(point_lower, P), [self.close_bounds_s[0], self.open_bounds_s[0]]])
        upper = np.concatenate([np.tile(point_upper, P), [self.close_bounds_s[1], self.open_bounds_s[1]]])
        return Bounds(lower=lower, upper=upper)

    def _reference_quat(self) -> F:
        return quat_from_rotvec(np.array(self.rotation_reference))

    def _check_vectors(self, vectors: ArrayLike) -> F:
        v = np.asarray(vectors, dtype=np.float64)
        if v.ndim == 1:
            v = v[None]
        if v.ndim != 2 or v.shape[1] != self.dimension:
            raise BadInputError(f"decision vectors must be (B, {self.dimension}), got shape {v.shape}",
                                f"6 per control point for {self.num_control_points} control points, then close_s and open_s")
        if not np.all(np.isfinite(v)):
            raise BadInputError("decision vectors have NaN or infinite values", "pass finite vectors (clip them to the bounds)")
        return v

    def _control_points(self, v: F) -> F:
        """Control points ``(B, P, 6)`` (rotation vectors of ``X_WT``) of vectors ``(B, D)``."""
        points = v[:, : 6 * self.num_control_points].reshape(v.shape[0], self.num_control_points, 6)
        quats = quat_multiply(quat_from_rotvec(points[..., 3:]), self._reference_quat())
        return np.concatenate([points[..., :3], rotvec_from_quat(quats)], axis=-1)

    # --- encode / decode -----------------------------------------------------------------

    def encode(self, spline: EESpline, schedule: GripperSchedule) -> F:
        """The decision vector ``(D,)`` of a spline (with this ``P``) and a gripper schedule.

        Each control rotation is written as the equivalent ``rho`` nearest the centre of the
        rotation bounds; a time of ``inf`` ("never") as the upper bound of that time. Nothing
        else is clipped (use ``bounds.clip``). ``decode(encode(s, g))`` reproduces ``s`` and
        ``g`` (their poses and finite times), and ``encode`` of a decoded vector gives it back
        when its ``rho`` lie within pi of the centre of the rotation bounds.
        """
        if spline.num_control_points != self.num_control_points:
            raise BadInputError(f"the spline has {spline.num_control_points} control points, the parameterization "
                                f"{self.num_control_points}", "refit it with fit_spline(..., num_control_points=P)")
        quats = quat_multiply(quat_from_rotvec(spline.control_points[:, 3:]), quat_conjugate(self._reference_quat())[None])
        centre = 0.5 * (np.array(self.rotation_lower) + np.array(self.rotation_upper))
        rho = nearest_equivalent(rotvec_from_quat(quats), np.broadcast_to(centre, quats.shape[:-1] + (3,)))
        close = self.close_bounds_s[1] if math.isinf(schedule.close_s) else schedule.close_s
        open_ = self.open_bounds_s[1] if math.isinf(schedule.open_s) else schedule.open_s
        return np.concatenate([np.concatenate([spline.control_points[:, :3], rho], axis=1).ravel(), [close, open_]])

    def decode(self, vectors: ArrayLike) -> list[tuple[EESpline, GripperSchedule]]:
        """The spline and gripper schedule of each decision vector ``(B, D)`` (or one ``(D,)``)."""
        v = self._check_vectors(vectors)
        points = self._control_points(v)
        return [
            (EESpline(points[b], self.duration_s), GripperSchedule(float(v[b, -2]), float(v[b, -1]), self.gripper_ramp_s))
            for b in range(v.shape[0])
        ]

    # --- to the robot --------------------------------------------------------------------

    def tcp_paths(self, vectors: ArrayLike) -> F:
        """``X_WT`` ``(B, T, 7)`` on the video clock for decision vectors ``(B, D)``."""
        return _sample(self._control_points(self._check_vectors(vectors)), self._basis)

    def gripper_commands(self, vectors: ArrayLike) -> F:
        """Gripper commands ``(B, T)`` in [0, 1] (1 = closed) on the video clock."""
        v = self._check_vectors(vectors)
        return gripper_command(self.times_s, v[:, -2:-1], v[:, -1:], self.gripper_ramp_s)

    def joint_targets(
        self,
        vectors: ArrayLike,
        kinematics: RobotKinematics,
        X_WB: ArrayLike,
        q_start: ArrayLike,
        **ik_options: Any,
    ) -> JointPlan:
        """Joint targets for decision vectors ``(B, D)`` (:func:`plan_joint_targets` of their TCP
        paths and gripper commands)."""
        v = self._check_vectors(vectors)
        return plan_joint_targets(self.tcp_paths(v), self.gripper_commands(v), kinematics, X_WB, q_start, **ik_options)


def plan_joint_targets(
    X_WT: ArrayLike,
    gripper: ArrayLike,
    kinematics: RobotKinematics,
    X_WB: ArrayLike,
    q_start: ArrayLike,
    **ik_options: Any,
) -> JointPlan:
    """Joint targets for TCP paths ``X_WT`` ``(B, T, 7)`` in W with gripper commands ``(B, T)``:
    each path is taken into the base frame (``X_BT = inv(X_WB) * X_WT``; ``X_WB`` ``(7,)`` or
    4x4 from the scene's ``robot.base_pose``) and solved by
    :meth:`RobotKinematics.solve_ik_batch` from ``q_start`` ``(J,)``, warm-started along the
    path; ``ik_options`` go to the solver (restarts default to 0 there: a restart may jump to
    another arm configuration mid-path)."""
    paths = np.asarray(X_WT, dtype=np.float64)
    X_BW = invert_pose(as_pose(X_WB, "X_WB"))
    X_BT = compose_poses(X_BW[None, None], paths)
    ik = kinematics.solve_ik_batch(X_BT, q_start, **ik_options)
    return JointPlan(
        joint_targets=ik.q,
        gripper_targets=np.asarray(gripper, dtype=np.float64),
        tcp_targets=paths,
        ik_success=np.all(ik.success, axis=1),
        ik_error_m=np.max(ik.position_error_m, axis=1),
        ik_error_rad=np.max(ik.rotation_error_rad, axis=1),
    )
