"""Robot kinematics: batched forward kinematics, the tool Jacobian and inverse kinematics.

:class:`RobotKinematics` is built by Pinocchio from a robot's URDF alone
(``pin.buildModelFromUrdf``; a whole-scene MJCF would lose free bodies, FACTS.md) with every
joint that is not an arm joint (the fingers) locked by ``pin.buildReducedModel``, so the model
has exactly the ``J`` arm joints of the :class:`~caster_core.robots.RobotDescription`.

Frames: ``B`` is the robot base (the description's ``base_link``), ``T`` the tool centre point
(``tcp_frame``). Every pose here is ``X_BT``, the TCP in the base frame; a caller in the world
frame converts with ``X_BT = inv(X_WB) * X_WT`` (:func:`caster_core.geometry.invert_pose`,
:func:`~caster_core.geometry.compose_poses`). Poses are ``(..., 7)`` = ``[x, y, z, qw, qx, qy,
qz]``; joint positions are rad.

Speed: Pinocchio parses the model and computes :meth:`RobotKinematics.tcp_jacobian`. The hot
paths run the same serial chain as numpy arrays over every row being solved at once
(:meth:`~RobotKinematics.tcp_pose`, and the IK while more than a few rows are still iterating),
so waypoint ``t`` of ``B`` paths costs about as many numpy calls as one; the last few rows finish
one by one on Pinocchio's own ``computeJointJacobians``, which is cheaper per row. The tests
check the numpy chain against Pinocchio's ``forwardKinematics`` and ``computeFrameJacobian``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_pose, matrix_to_quat, normalize_quat, quat_to_matrix, rotvec_from_quat
from caster_core.robots import RobotDescription, robot_description

__all__ = ["IKResult", "RobotKinematics"]

F = NDArray[np.float64]

_NULL_REGULARIZATION = 1e-10
"""Added to ``J J^T`` in the null-space projector of the posture pull (m^2, rad^2)."""

_STALL_RAD = 1e-9
"""A step whose largest joint motion (after clamping to the limits) is below this ends the attempt."""

_PROGRESS = 1e-3
"""A step makes progress when it lowers the attempt's best score by at least this fraction."""

_VECTOR_ROWS = 6
"""Rows iterated as one numpy batch while more than this many are still going."""

_LIMIT_SLACK = 1e-9
"""How far (rad) a start configuration may lie outside the joint limits before it is refused."""


@dataclass(frozen=True, eq=False)
class IKResult:
    """Inverse kinematics of one path ``(T,)`` or a batch of paths ``(B, T)`` (the leading shape).

    ``q`` ``(..., T, J)`` rad, always within the joint limits: the solution where ``success``
    is true, otherwise the best attempt (smallest error relative to the tolerances);
    ``success`` ``bool (..., T)``: both tolerances met; ``position_error_m`` and
    ``rotation_error_rad`` ``(..., T)`` of the returned ``q``; ``iterations`` ``int (..., T)``
    damped least-squares steps taken for the waypoint, restarts included.
    """

    q: F
    success: NDArray[np.bool_]
    position_error_m: F
    rotation_error_rad: F
    iterations: NDArray[np.int64]

    def __post_init__(self) -> None:
        lead = np.shape(self.success)
        for name, dtype in (("q", np.float64), ("success", np.bool_), ("position_error_m", np.float64),
                            ("rotation_error_rad", np.float64), ("iterations", np.int64)):
            value = np.array(getattr(self, name), dtype=dtype, copy=True)
            expected = value.shape[:-1] if name == "q" else value.shape
            if expected != lead:
                raise ValueError(f"IKResult.{name} has shape {value.shape}; leading shape must be {lead}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def all_success(self) -> bool:
        """True when every waypoint was solved."""
        return bool(np.all(self.success))


@dataclass(frozen=True)
class IKOptions:
    """Settings of :meth:`RobotKinematics.solve_ik` (see there for what each does)."""

    tolerance_m: float = 1e-4
    tolerance_rad: float = 1e-3
    max_iterations: int = 200
    damping: float = 1e-2
    max_step_rad: float = 0.5
    posture_gain: float = 0.0
    patience: int = 10
    restarts: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        checks = [
            (self.tolerance_m > 0 and self.tolerance_rad > 0, "tolerance_m and tolerance_rad must be > 0"),
            (self.max_iterations >= 0, "max_iterations must be >= 0"),
            (self.damping > 0, "damping must be > 0 (it keeps the step finite near singularities)"),
            (self.max_step_rad > 0, "max_step_rad must be > 0"),
            (self.posture_gain >= 0, "posture_gain must be >= 0"),
            (self.patience >= 1, "patience must be >= 1"),
            (self.restarts >= 0, "restarts must be >= 0"),
        ]
        finite = np.isfinite([self.tolerance_m, self.tolerance_rad, self.damping, self.max_step_rad, self.posture_gain]).all()
        for ok, message in checks:
            if not (ok and finite):
                raise BadInputError(f"solve_ik: {message} and finite", "see RobotKinematics.solve_ik for the accepted values")


class RobotKinematics:
    """Forward and inverse kinematics of an arm's ``J`` joints, in the base frame ``B``.

    Build it with :meth:`load`. ``lower``/``upper`` ``(J,)`` are the URDF joint limits (rad),
    ``joint_names`` the arm joints in order, ``model`` the reduced Pinocchio model. An instance
    keeps one Pinocchio ``Data`` for its work: use one instance per thread.
    """

    def __init__(self, description: RobotDescription, model: pin.Model) -> None:
        self.description = description
        self.model = model
        self._data = model.createData()
        self._tcp_id = model.getFrameId(description.tcp_frame)
        self._base_id = model.getFrameId(description.base_link)
        J = model.nq
        self.joint_names: tuple[str, ...] = tuple(model.names[i] for i in range(1, model.njoints))
        lower = np.array(model.lowerPositionLimit, dtype=np.float64)
        upper = np.array(model.upperPositionLimit, dtype=np.float64)
        speed = np.array(model.velocityLimit, dtype=np.float64)
        lower.setflags(write=False)
        upper.setflags(write=False)
        speed.setflags(write=False)
        self._lower, self._upper, self._speed = lower, upper, speed

        # The serial chain as arrays: joint j's frame sits at the fixed placement P_j (4x4) in
        # its parent joint's frame and turns about the unit axis a_j of its own frame. The base
        # frame B is folded into P_0 so the chain starts in B; the TCP frame's placement closes it.
        data = model.createData()
        pin.computeJointJacobians(model, data, pin.neutral(model))
        pin.updateFramePlacements(model, data)
        X_0B = data.oMf[self._base_id]
        self._R_0B = np.array(X_0B.rotation)
        self._p_0B = np.array(X_0B.translation)
        self._placements = np.zeros((J, 4, 4))
        axes = np.empty((J, 3))
        for i in range(1, model.njoints):
            placement = X_0B.inverse() * model.jointPlacements[i] if i == 1 else model.jointPlacements[i]
            self._placements[i - 1] = placement.homogeneous
            motion = pin.getJointJacobian(model, data, i, pin.LOCAL)[:, model.joints[i].idx_v]
            if not (np.allclose(motion[:3], 0.0) and np.isclose(np.linalg.norm(motion[3:]), 1.0)):
                raise BadInputError(f"robot '{description.name}': joint {model.names[i]} is not revolute",
                                    "RobotKinematics supports serial arms of revolute joints")
            axes[i - 1] = motion[3:]
        self._tcp_placement = np.array(model.frames[self._tcp_id].placement.homogeneous)
        self._axes = axes
        # Rodrigues' formula per joint: Rot(a, q) = A + cos(q) (I - A) + sin(q) K.
        self._axis_K = np.array([[[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]] for a in axes])
        self._axis_A = np.einsum("ji,jk->jik", axes, axes)
        self._axis_I_A = np.eye(3) - self._axis_A

    # --- construction --------------------------------------------------------------------

    @classmethod
    def load(cls, description: RobotDescription | str) -> RobotKinematics:
        """Kinematics of ``description`` (or a robot name for
        :func:`caster_core.robots.robot_description`): its URDF with the non-arm joints locked
        at their neutral positions."""
        if isinstance(description, str):
            description = robot_description(description)
        full = pin.buildModelFromUrdf(str(description.urdf_path))
        names = [full.names[i] for i in range(1, full.njoints)]
        missing = [name for name in description.arm_joints if name not in names]
        if missing:
            raise BadInputError(
                f"robot '{description.name}': arm joints {missing} are not in {description.urdf_path.name}",
                f"the URDF has joints {names}",
            )
        lock = [full.getJointId(name) for name in names if name not in description.arm_joints]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        arm = tuple(model.names[i] for i in range(1, model.njoints))
        if arm != tuple(description.arm_joints):
            raise BadInputError(
                f"robot '{description.name}': the model's joint order {list(arm)} differs from arm_joints",
                "list arm_joints from the base to the tool",
            )
        for i in range(1, model.njoints):
            joint = model.joints[i]
            if joint.nq != 1 or model.parents[i] != i - 1:
                raise BadInputError(
                    f"robot '{description.name}': joint {model.names[i]} is not a one-axis joint of a serial chain",
                    "RobotKinematics supports serial arms of revolute joints",
                )
        for frame in (description.tcp_frame, description.base_link):
            if not model.existFrame(frame):
                raise BadInputError(f"robot '{description.name}': frame '{frame}' is not in the URDF",
                                    "check tcp_frame and base_link of the robot description")
        return cls(description, model)

    # --- properties ----------------------------------------------------------------------

    @property
    def num_joints(self) -> int:
        """``J``, the number of arm joints."""
        return int(self.model.nq)

    @property
    def lower(self) -> F:
        """Lower joint limits ``(J,)`` rad (read-only)."""
        return self._lower

    @property
    def upper(self) -> F:
        """Upper joint limits ``(J,)`` rad (read-only)."""
        return self._upper

    @property
    def velocity_limits(self) -> F:
        """Joint speed limits ``(J,)`` rad/s, from the URDF (read-only)."""
        return self._speed

    @property
    def home(self) -> F:
        """The description's home configuration ``(J,)`` rad."""
        return self.description.home

    # --- forward kinematics --------------------------------------------------------------

    def _check_q(self, q: ArrayLike, what: str = "q") -> F:
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.num_joints:
            raise BadInputError(f"{what} must be (..., {self.num_joints}) rad, got shape {q.shape}",
                                f"one value per arm joint: {', '.join(self.joint_names)}")
        if not np.all(np.isfinite(q)):
            raise BadInputError(f"{what} has NaN or infinite values", "pass finite joint positions in rad")
        return q

    def _frames(self, q: F) -> tuple[F, F]:
        """``X_B(joint j)`` ``(N, J, 4, 4)`` after each joint's rotation, for ``q`` ``(N, J)``
        (a revolute joint keeps its origin and axis, so they are read from the same frame), and
        the last joint's frame ``(N, 4, 4)`` as the chain computed it."""
        N, J = q.shape
        local = np.zeros((N, J, 4, 4))
        local[..., :3, :3] = self._axis_A + np.cos(q)[..., None, None] * self._axis_I_A + np.sin(q)[..., None, None] * self._axis_K
        local[..., 3, 3] = 1.0
        local = self._placements @ local
        frames = np.empty((N, J, 4, 4))
        current = local[:, 0]
        frames[:, 0] = current
        for j in range(1, J):
            current = current @ local[:, j]
            frames[:, j] = current
        return frames, current

    def _chain(self, q: F, jacobian: bool) -> tuple[F, F, F | None]:
        """TCP position ``(N, 3)`` and rotation ``(N, 3, 3)`` in B and, if asked, the
        LOCAL_WORLD_ALIGNED Jacobian ``(N, 6, J)`` for joint positions ``q`` ``(N, J)``."""
        N, J = q.shape
        frames, last = self._frames(q)
        tcp = last @ self._tcp_placement
        p, R = tcp[:, :3, 3], tcp[:, :3, :3]
        if not jacobian:
            return p, R, None
        axes = (frames[:, :, :3, :3] @ self._axes[:, :, None])[..., 0]
        jac = np.empty((N, 6, J))
        # axis x (TCP - joint origin) written out: the products np.cross computes, bit for bit,
        # without its axis bookkeeping (IK of a 32-path batch 6-16 % faster).
        arm = p[:, None, :] - frames[:, :, :3, 3]
        jac[:, 0] = axes[..., 1] * arm[..., 2] - axes[..., 2] * arm[..., 1]
        jac[:, 1] = axes[..., 2] * arm[..., 0] - axes[..., 0] * arm[..., 2]
        jac[:, 2] = axes[..., 0] * arm[..., 1] - axes[..., 1] * arm[..., 0]
        jac[:, 3:] = axes.transpose(0, 2, 1)
        return p, R, jac

    def joint_frames(self, q: ArrayLike) -> F:
        """``X_B(joint j)`` ``(..., J, 4, 4)``: each arm joint's frame (Pinocchio's joint
        frame, after the joint's rotation; the frame its child link's geometry is placed in) in
        the base frame, for joint positions ``q`` ``(..., J)`` rad."""
        q = self._check_q(q)
        J = self.num_joints
        return self._frames(q.reshape(-1, J))[0].reshape(q.shape[:-1] + (J, 4, 4))

    def tcp_pose(self, q: ArrayLike) -> F:
        """``X_BT`` ``(..., 7)``, the TCP in the base frame, for joint positions ``q`` ``(..., J)`` rad."""
        q = self._check_q(q)
        flat = q.reshape(-1, self.num_joints)
        p, R, _ = self._chain(flat, jacobian=False)
        return np.concatenate([p, matrix_to_quat(R)], axis=-1).reshape(q.shape[:-1] + (7,))

    def tcp_matrix(self, q: ArrayLike) -> F:
        """``X_BT`` as a 4x4 matrix for one configuration ``q`` ``(J,)`` rad."""
        q = self._check_q(q)
        if q.ndim != 1:
            raise BadInputError(f"tcp_matrix takes one configuration ({self.num_joints},), got {q.shape}",
                                "use tcp_pose for batches")
        p, R, _ = self._chain(q[None], jacobian=False)
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R[0], p[0]
        return X

    def tcp_jacobian(self, q: ArrayLike) -> F:
        """The TCP Jacobian ``(6, J)`` at ``q`` ``(J,)``: rows are the linear then angular
        velocity of the TCP (m/s, rad/s per rad/s of joint speed) with axes of the base frame B
        and the TCP as the point (Pinocchio's LOCAL_WORLD_ALIGNED)."""
        q = self._check_q(q)
        if q.ndim != 1:
            raise BadInputError(f"tcp_jacobian takes one configuration ({self.num_joints},), got {q.shape}",
                                "loop over the batch")
        J0 = pin.computeFrameJacobian(self.model, self._data, q, self._tcp_id, pin.LOCAL_WORLD_ALIGNED)
        R_B0 = self._R_0B.T
        return np.concatenate([R_B0 @ J0[:3], R_B0 @ J0[3:]], axis=0)

    def random_configurations(self, count: int, seed: int | np.random.Generator) -> F:
        """``(count, J)`` joint positions drawn uniformly within the limits."""
        rng = np.random.default_rng(seed)
        return rng.uniform(self._lower, self._upper, size=(count, self.num_joints))

    # --- inverse kinematics --------------------------------------------------------------

    def solve_ik(self, X_BT: ArrayLike, q_start: ArrayLike, options: IKOptions | None = None, **overrides: Any) -> IKResult:
        """Joint positions that put the TCP at each pose of a path, by damped least squares.

        ``X_BT`` ``(T, 7)`` targets in the base frame (a single ``(7,)`` pose or 4x4 matrix is
        a path of one); ``q_start`` ``(J,)`` rad, within the limits, starts waypoint 0, and
        waypoint ``t`` starts from the result of ``t - 1`` (solved or not).

        Each step is ``dq = J^T (J J^T + damping^2 I)^-1 e`` for the 6-D error ``e`` (position
        in m, then the rotation vector of ``R_target R^T`` in rad, base-frame axes; ``J`` from
        :meth:`tcp_jacobian`), plus, when ``posture_gain > 0``, ``posture_gain * (q_start - q)``
        projected into the null space of ``J``; the step is scaled so that no joint moves more
        than ``max_step_rad`` and ``q + dq`` is clamped into ``[lower, upper]``. A waypoint
        succeeds when the position error is at most ``tolerance_m`` and the rotation error at
        most ``tolerance_rad``. An attempt ends after ``max_iterations`` steps, after a clamped
        step that moves no joint by more than 1e-9 rad, or after ``patience`` steps in a row
        that each fail to lower its best score (the larger of error / tolerance) by 0.1 %:
        the solver has settled somewhere other than the target (out of reach, pinned at a
        limit). Where a waypoint fails, up to ``restarts`` more attempts start from
        configurations drawn uniformly within the limits (the draws depend on ``seed`` and the
        waypoint index only); the best attempt is kept. Returns :class:`IKResult` with leading
        shape ``(T,)``.

        Settings come from ``options`` (default :class:`IKOptions`) with keyword ``overrides``
        (``solve_ik(X, q, restarts=10)``).
        """
        targets = np.asarray(X_BT, dtype=np.float64)
        if targets.shape == (4, 4):
            targets = matrix_to_pose(targets)
        if targets.shape == (7,):
            targets = targets[None]
        if targets.ndim != 2 or targets.shape[1] != 7:
            raise BadInputError(f"X_BT must be (T, 7) poses, got shape {targets.shape}",
                                "one [x, y, z, qw, qx, qy, qz] row per waypoint, in the base frame")
        result = self.solve_ik_batch(targets[None], q_start, options, **overrides)
        return IKResult(q=result.q[0], success=result.success[0], position_error_m=result.position_error_m[0],
                        rotation_error_rad=result.rotation_error_rad[0], iterations=result.iterations[0])

    def solve_ik_batch(
        self, X_BT: ArrayLike, q_start: ArrayLike, options: IKOptions | None = None, **overrides: Any
    ) -> IKResult:
        """:meth:`solve_ik` for ``B`` paths at once: ``X_BT`` ``(B, T, 7)``, ``q_start``
        ``(J,)`` (shared) or ``(B, J)``. Every path is warm-started along itself and gets the
        result :meth:`solve_ik` would give it alone (equal up to rounding: the B paths'
        waypoint ``t`` are iterated together as numpy arrays). Returns :class:`IKResult` with
        leading shape ``(B, T)``."""
        try:
            settings = dataclasses.replace(options or IKOptions(), **overrides)
        except TypeError as exc:
            raise BadInputError(f"solve_ik: {exc}", f"settings: {', '.join(f.name for f in dataclasses.fields(IKOptions))}") from exc
        targets = np.asarray(X_BT, dtype=np.float64)
        if targets.ndim != 3 or targets.shape[2] != 7 or targets.shape[1] == 0:
            raise BadInputError(f"X_BT must be (B, T, 7) poses with T >= 1, got shape {targets.shape}",
                                "one path of [x, y, z, qw, qx, qy, qz] rows per batch element, in the base frame")
        norms = np.linalg.norm(targets[..., 3:], axis=-1)
        if not np.all(np.isfinite(targets)) or np.any(norms < 1e-9):
            raise BadInputError("X_BT has non-finite values or zero quaternions", "pass finite poses with unit quaternions")
        B, T, _ = targets.shape
        J = self.num_joints
        q0 = self._check_q(q_start, "q_start")
        if q0.shape == (J,):
            q0 = np.broadcast_to(q0, (B, J))
        if q0.shape != (B, J):
            raise BadInputError(f"q_start must be ({J},) or ({B}, {J}), got shape {q0.shape}",
                                "one start configuration, or one per path")
        outside = (q0 < self._lower - _LIMIT_SLACK) | (q0 > self._upper + _LIMIT_SLACK)
        if np.any(outside):
            joints = sorted({self.joint_names[j] for j in np.nonzero(outside)[1]})
            raise BadInputError(f"q_start is outside the joint limits at {joints}",
                                "start from a configuration within RobotKinematics.lower/upper")
        q0 = np.clip(q0, self._lower, self._upper)

        p_target = targets[..., :3]
        R_target = quat_to_matrix(normalize_quat(targets[..., 3:]))
        q_out = np.empty((B, T, J))
        pos_out = np.empty((B, T))
        rot_out = np.empty((B, T))
        it_out = np.zeros((B, T), dtype=np.int64)
        ok_out = np.zeros((B, T), dtype=bool)
        q_prev = np.array(q0)
        rest = np.array(q0)
        for t in range(T):
            q, pos, rot, score, its = self._solve(p_target[:, t], R_target[:, t], q_prev, rest, settings)
            if settings.restarts > 0 and np.any(score > 1.0):
                rng = np.random.default_rng([settings.seed, t])
                starts = rng.uniform(self._lower, self._upper, size=(settings.restarts, J))
                for start in starts:
                    failing = np.nonzero(score > 1.0)[0]
                    if failing.size == 0:
                        break
                    q_r, pos_r, rot_r, score_r, its_r = self._solve(
                        p_target[failing, t], R_target[failing, t], np.broadcast_to(start, (failing.size, J)),
                        rest[failing], settings,
                    )
                    its[failing] += its_r
                    better = score_r < score[failing]
                    rows = failing[better]
                    q[rows], pos[rows], rot[rows], score[rows] = q_r[better], pos_r[better], rot_r[better], score_r[better]
            q_out[:, t], pos_out[:, t], rot_out[:, t], it_out[:, t] = q, pos, rot, its
            ok_out[:, t] = score <= 1.0
            q_prev = q
        return IKResult(q=q_out, success=ok_out, position_error_m=pos_out, rotation_error_rad=rot_out, iterations=it_out)

    def _solve(self, p_target: F, R_target: F, q_init: F, q_rest: F, s: IKOptions) -> tuple[F, F, F, F, NDArray[np.int64]]:
        """Damped least squares for ``N`` independent targets (positions ``(N, 3)``, rotations
        ``(N, 3, 3)``, frame B) from ``q_init`` ``(N, J)``. Returns the best ``q`` ``(N, J)``,
        its position and rotation errors and score ``(N,)`` (the larger of error / tolerance;
        <= 1 is success) and the steps taken ``(N,)``.

        The rows are iterated together as numpy arrays while more than ``_VECTOR_ROWS`` are
        still going; the last few finish one by one on Pinocchio, whose per-row step is cheaper
        than a vectorized step over a handful of rows. Both run the same step.
        """
        N, J = q_init.shape
        state = _State(
            q=np.array(q_init), best_q=np.array(q_init), best_pos=np.full(N, np.inf), best_rot=np.full(N, np.inf),
            best_score=np.full(N, np.inf), iterations=np.zeros(N, dtype=np.int64), stale=np.zeros(N, dtype=np.int64),
        )
        active = np.arange(N)
        damping2 = s.damping**2 * np.eye(6)
        k = 0
        while active.size > _VECTOR_ROWS:
            qa = state.q[active]
            p, R, jac = self._chain(qa, jacobian=True)
            assert jac is not None
            error = np.empty((active.size, 6))
            error[:, :3] = p_target[active] - p
            error[:, 3:] = rotvec_from_quat(matrix_to_quat(R_target[active] @ R.transpose(0, 2, 1)))
            pos = np.linalg.norm(error[:, :3], axis=1)
            rot = np.linalg.norm(error[:, 3:], axis=1)
            score = np.maximum(pos / s.tolerance_m, rot / s.tolerance_rad)
            progress = score < (1.0 - _PROGRESS) * state.best_score[active]
            state.stale[active] = np.where(progress, 0, state.stale[active] + 1)
            better = score < state.best_score[active]
            rows = active[better]
            state.best_q[rows], state.best_pos[rows], state.best_rot[rows] = qa[better], pos[better], rot[better]
            state.best_score[rows] = score[better]
            going = (score > 1.0) & (state.stale[active] < s.patience)
            if k == s.max_iterations:
                return state.result()
            active, qa, error, jac = active[going], qa[going], error[going], jac[going]
            jacT = jac.transpose(0, 2, 1)
            dq = (jacT @ np.linalg.solve(jac @ jacT + damping2, error[..., None]))[..., 0]
            if s.posture_gain > 0:
                # The pull's component in the null space of J, by an (almost) undamped
                # projector so that the pull cannot hold the TCP away from its target.
                pull = s.posture_gain * (q_rest[active] - qa)
                y = np.linalg.solve(jac @ jacT + _NULL_REGULARIZATION * np.eye(6), (jac @ pull[..., None]))
                dq += pull - (jacT @ y)[..., 0]
            biggest = np.max(np.abs(dq), axis=1)
            dq *= np.minimum(1.0, s.max_step_rad / np.maximum(biggest, 1e-300))[:, None]
            q_new = np.clip(qa + dq, self._lower, self._upper)
            moved = np.max(np.abs(q_new - qa), axis=1) > _STALL_RAD
            state.q[active] = q_new
            state.iterations[active] += 1
            active = active[moved]
            k += 1
        for i in active:
            self._finish_row(int(i), k, p_target[i], R_target[i], q_rest[i], s, state)
        return state.result()

    def _finish_row(self, i: int, k: int, p_target: F, R_target: F, q_rest: F, s: IKOptions, state: _State) -> None:
        """Continue row ``i`` of ``state`` from step ``k`` with Pinocchio's kinematics (frame 0
        of the model; errors and steps are the same as in B, whose axes differ by a rotation)."""
        model, data, frame = self.model, self._data, self._tcp_id
        p0 = self._R_0B @ p_target + self._p_0B
        R0 = self._R_0B @ R_target
        damping2 = s.damping**2 * np.eye(6)
        q = state.q[i].copy()
        error = np.empty(6)
        for step in range(k, s.max_iterations + 1):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, frame)
            X = data.oMf[frame]
            error[:3] = p0 - X.translation
            error[3:] = pin.log3(R0 @ X.rotation.T)
            pos = float(np.sqrt(error[:3] @ error[:3]))
            rot = float(np.sqrt(error[3:] @ error[3:]))
            score = max(pos / s.tolerance_m, rot / s.tolerance_rad)
            state.stale[i] = 0 if score < (1.0 - _PROGRESS) * state.best_score[i] else state.stale[i] + 1
            if score < state.best_score[i]:
                state.best_q[i], state.best_pos[i], state.best_rot[i], state.best_score[i] = q, pos, rot, score
            if score <= 1.0 or step == s.max_iterations or state.stale[i] >= s.patience:
                break
            jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping2, error)
            if s.posture_gain > 0:
                pull = s.posture_gain * (q_rest - q)
                dq += pull - jac.T @ np.linalg.solve(jac @ jac.T + _NULL_REGULARIZATION * np.eye(6), jac @ pull)
            biggest = float(np.max(np.abs(dq)))
            if biggest > s.max_step_rad:
                dq *= s.max_step_rad / biggest
            q_new = np.clip(q + dq, self._lower, self._upper)
            state.iterations[i] += 1
            moved = float(np.max(np.abs(q_new - q))) > _STALL_RAD
            q = q_new
            if not moved:
                break


@dataclass
class _State:
    """Per-row solver state: current ``q`` ``(N, J)``, the best attempt so far and steps taken."""

    q: F
    best_q: F
    best_pos: F
    best_rot: F
    best_score: F
    iterations: NDArray[np.int64]
    stale: NDArray[np.int64]

    def result(self) -> tuple[F, F, F, F, NDArray[np.int64]]:
        return self.best_q, self.best_pos, self.best_rot, self.best_score, self.iterations
