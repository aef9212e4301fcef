"""Trajectories as smooth changes of a seed: the decision vector a video-seeded run searches.

A run starts from a seed (:mod:`caster_core.seeding`): a TCP path ``X_WT`` sampled on the video
clock and a gripper schedule of one or more grasps. :class:`ResidualParameterization` makes
every candidate that path plus a smooth change:

    p(t) = p_seed(t) + e(t) sum_k b_k(t) dp_k                 (W, m)
    R(t) = exp(e(t) sum_k b_k(t) drho_k) R_seed(t)            (a turn in W's axes, rad)
    grasp g closes at close_g and opens at open_g + dopen_g    (s)

with ``b_k`` the ``P`` weights of the uniform cubic B-spline of
:func:`caster_core.trajectory.spline_basis` and ``e(t)`` in [0, 1] an envelope that is 0 in the
seed's ``fixed_windows_s`` (the grasps: from moving in to just after the lift) and rises to 1
over ``fade_s`` either side of them, so the fingers close exactly where the seed's grasp, chosen
on the object's geometry (and, with a physics check, tried in the twin), puts them. The vector
is ``x = [dp_0, drho_0, ..., dp_{P-1}, drho_{P-1}, dopen_0, ..., dopen_{E-1}]``,
``D = 6 P + E`` for ``E`` grasps: the paper's ``xi in R^{6P}`` plus when each grasp lets go.
``x = 0`` is the seed exactly, sample for sample (Retarget executes it unchanged), and a
searching optimizer explores smooth changes around it inside symmetric bounds
(``position_range_m``, ``rotation_range_rad``, ``time_range_s``). A grasp that never opens
(``open_s = inf``) stays closed whatever its shift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import is_valid_pose, quat_from_rotvec, quat_multiply
from caster_core.kinematics import RobotKinematics
from caster_core.trajectory import GripperSchedule, JointPlan, gripper_command, plan_joint_targets, spline_basis
from caster_core.types import Bounds

__all__ = ["ResidualParameterization"]

F = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ResidualParameterization:
    """The decision vector of the module docstring around ``seed_path`` ``(T, 7)`` (``X_WT`` on
    the video clock: frame ``i`` at ``i / fps``) and ``grasps`` (one :class:`GripperSchedule`
    each, in order; their ``ramp_s`` must agree).

    Bounds: each residual position within ``+-position_range_m`` (m), each residual rotation
    vector component within ``+-rotation_range_rad`` (rad), each opening shift within
    ``+-time_range_s`` (s). The spline stays inside any box that holds its control points, so
    the TCP never leaves the seed path by more than ``sqrt(3) * position_range_m``;
    ``fixed_windows_s`` ``((t0, t1), ...)`` are kept exactly, the change fading in over
    ``fade_s`` (s) either side (cosine).
    """

    seed_path: F
    grasps: tuple[GripperSchedule, ...]
    num_control_points: int
    fps: float
    position_range_m: float = 0.10
    rotation_range_rad: float = 0.35
    time_range_s: float = 0.5
    fixed_windows_s: tuple[tuple[float, float], ...] = ()
    fade_s: float = 0.25
    _basis: F = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        path = np.array(self.seed_path, dtype=np.float64, copy=True)
        if path.ndim != 2 or path.shape[1] != 7 or path.shape[0] < 2 or not is_valid_pose(path):
            raise BadInputError(f"seed_path must be finite (T, 7) TCP poses with unit quaternions and T >= 2, got shape "
                                f"{path.shape}", "the seed's X_WT on the video clock")
        path.setflags(write=False)
        grasps = tuple(self.grasps)
        if any(not isinstance(g, GripperSchedule) for g in grasps):
            raise BadInputError("grasps must be GripperSchedule objects", "one per grasp of the seed, in order")
        if len({g.ramp_s for g in grasps}) > 1:
            raise BadInputError("every grasp of a seed must use the same gripper ramp", f"got {[g.ramp_s for g in grasps]}")
        P = self.num_control_points
        if not isinstance(P, int | np.integer) or P < 2:
            raise BadInputError(f"num_control_points must be an integer >= 2, got {P!r}", "a dozen for a clip of a few seconds")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise BadInputError(f"fps must be > 0, got {self.fps!r}", "the video clock, e.g. 24 fps")
        for name in ("position_range_m", "rotation_range_rad", "time_range_s", "fade_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise BadInputError(f"ResidualParameterization.{name} must be finite and >= 0, got {value}", "see the defaults")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "seed_path", path)
        object.__setattr__(self, "grasps", grasps)
        object.__setattr__(self, "num_control_points", int(P))
        object.__setattr__(self, "fps", float(self.fps))
        windows = tuple((float(a), float(b)) for a, b in self.fixed_windows_s)
        if any(not (np.isfinite(a) and np.isfinite(b) and a <= b) for a, b in windows):
            raise BadInputError(f"fixed_windows_s must be finite (t0, t1) pairs with t0 <= t1, got {windows}",
                                "the seed's grasp windows in s")
        object.__setattr__(self, "fixed_windows_s", windows)
        # The envelope folded into the basis: b_k(t) e(t).
        times = self.times_s
        envelope = np.ones_like(times)
        for a, b in windows:
            gap = np.maximum(a - times, 0.0) + np.maximum(times - b, 0.0)
            rise = np.clip(gap / self.fade_s, 0.0, 1.0) if self.fade_s > 0 else (gap > 0).astype(np.float64)
            envelope = np.minimum(envelope, 0.5 * (1.0 - np.cos(np.pi * rise)))
        basis = spline_basis(times, int(P), self.duration_s) * envelope[:, None]
        basis.setflags(write=False)
        object.__setattr__(self, "_basis", basis)

    # --- the clock and the layout --------------------------------------------------------

    @property
    def num_frames(self) -> int:
        return int(self.seed_path.shape[0])

    @property
    def duration_s(self) -> float:
        return (self.num_frames - 1) / self.fps

    @property
    def times_s(self) -> F:
        """Frame times ``(T,)`` = ``arange(num_frames) / fps``."""
        return np.arange(self.num_frames) / self.fps

    @property
    def num_grasps(self) -> int:
        return len(self.grasps)

    @property
    def gripper_ramp_s(self) -> float:
        return self.grasps[0].ramp_s if self.grasps else GripperSchedule(0.0).ramp_s

    @property
    def dimension(self) -> int:
        """``D = 6 P + E``."""
        return 6 * self.num_control_points + self.num_grasps

    @property
    def bounds(self) -> Bounds:
        """Symmetric box bounds ``(D,)`` around 0 in the layout of the module docstring."""
        point = np.array([self.position_range_m] * 3 + [self.rotation_range_rad] * 3)
        upper = np.concatenate([np.tile(point, self.num_control_points), np.full(self.num_grasps, self.time_range_s)])
        return Bounds(lower=-upper, upper=upper)

    @property
    def zero(self) -> F:
        """The seed itself: ``(D,)`` zeros."""
        return np.zeros(self.dimension)

    def _check(self, vectors: ArrayLike) -> F:
        v = np.asarray(vectors, dtype=np.float64)
        if v.ndim == 1:
            v = v[None]
        if v.ndim != 2 or v.shape[1] != self.dimension:
            raise BadInputError(f"decision vectors must be (B, {self.dimension}), got shape {v.shape}",
                                f"6 per control point for {self.num_control_points} control points, then 1 per grasp "
                                f"({self.num_grasps})")
        if not np.all(np.isfinite(v)):
            raise BadInputError("decision vectors have NaN or infinite values", "pass finite vectors (clip them to the bounds)")
        return v

    # --- to the robot --------------------------------------------------------------------

    def tcp_paths(self, vectors: ArrayLike) -> F:
        """``X_WT`` ``(B, T, 7)`` on the video clock for decision vectors ``(B, D)``."""
        v = self._check(vectors)
        points = v[:, : 6 * self.num_control_points].reshape(v.shape[0], self.num_control_points, 6)
        change = np.einsum("tp,bpi->bti", self._basis, points)  # (B, T, 6)
        positions = self.seed_path[None, :, :3] + change[..., :3]
        turns = quat_from_rotvec(change[..., 3:])  # unit quaternions: their product needs no normalizing
        rotations = quat_multiply(turns, np.broadcast_to(self.seed_path[None, :, 3:], turns.shape))
        return np.concatenate([positions, rotations], axis=-1)

    def schedules(self, vectors: ArrayLike) -> tuple[F, F]:
        """``close_s`` ``(B, E)`` of the grasps and their ``open_s`` shifted by the vectors' last
        ``E`` entries (``inf`` stays ``inf``)."""
        v = self._check(vectors)
        shifts = v[:, 6 * self.num_control_points:]
        close = np.broadcast_to(np.array([g.close_s for g in self.grasps], dtype=np.float64)[None], shifts.shape)
        open_ = np.array([g.open_s for g in self.grasps], dtype=np.float64)[None] + shifts
        return close, open_

    def gripper_commands(self, vectors: ArrayLike) -> F:
        """Gripper commands ``(B, T)`` in [0, 1] (1 = closed) on the video clock."""
        close, open_ = self.schedules(vectors)
        return gripper_command(self.times_s, close, open_, self.gripper_ramp_s)

    def joint_targets(
        self,
        vectors: ArrayLike,
        kinematics: RobotKinematics,
        X_WB: ArrayLike,
        q_start: ArrayLike,
        **ik_options: Any,
    ) -> JointPlan:
        """Joint targets for decision vectors ``(B, D)`` (see
        :func:`caster_core.trajectory.plan_joint_targets`)."""
        v = self._check(vectors)
        return plan_joint_targets(self.tcp_paths(v), self.gripper_commands(v), kinematics, X_WB, q_start, **ik_options)
