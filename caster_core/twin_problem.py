"""The :class:`~caster_core.protocols.Problem` the optimizer sees: trajectories scored in the twin.

A candidate is a decision vector of a :class:`~caster_core.trajectory.Parameterization` (in a
video-seeded run, a :class:`~caster_core.residual.ResidualParameterization`: a smooth change of
the seed). :class:`TwinProblem` maps a batch ``(B, D)`` through inverse kinematics to joint
targets (the parameterization's ``joint_targets``), rolls them out in
a loaded :class:`~caster_core.protocols.Simulator` (its state is restored before each rollout,
so an evaluation depends on the candidates only), reads the features of the objects' motion
with a :class:`~caster_core.protocols.FeatureExtractor` and compares them with the
:class:`~caster_core.types.FeatureReference`:

    cost_b = sum_t w_t ||f_bt - r_t||_2 / sum_t w_t                     (feature units, e.g. m)

Constraint columns (:attr:`TwinProblem.constraint_names`), each 0 when satisfied:

- ``irrelevant_force_n``: ``max_m max(F_bm - max_force_n, 0)`` over the task's ``irrelevant``
  objects that the twin reports (``F_bm`` the peak contact force of the rollout, N;
  ``max_force_n`` from ``task.constraints``);
- ``joint_limit_rad`` (only when ``task.constraints.joint_limits``): ``max(-margin_b -
  joint_limit_tolerance_rad, 0)`` with ``margin_b`` the rollout's ``joint_limit_margin`` (rad);
- ``ik_position_m`` and ``ik_rotation_rad``: ``max(e_b - tolerance, 0)`` of the worst IK
  position / rotation error along the path (the joint targets do not reach the TCP path by
  more than ``ik_tolerance_m`` / ``ik_tolerance_rad``);
- ``unstable``: 1 where the twin diverged, the candidate was not finite or its features were
  not finite; such a row gets the finite cost ``unstable_cost`` and 0 in the rollout columns.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.kinematics import RobotKinematics
from caster_core.protocols import FeatureExtractor, Simulator
from caster_core.specs import TaskSpec
from caster_core.trajectory import JointPlan, Parameterization
from caster_core.types import Bounds, Evaluation, FeatureReference, RolloutBatch

__all__ = [
    "FORCE_COLUMN",
    "IK_POSITION_COLUMN",
    "IK_ROTATION_COLUMN",
    "JOINT_LIMIT_COLUMN",
    "UNSTABLE_COLUMN",
    "UNSTABLE_COST",
    "TwinEvaluation",
    "TwinProblem",
    "weighted_feature_cost",
]

F = NDArray[np.float64]

FORCE_COLUMN = "irrelevant_force_n"
JOINT_LIMIT_COLUMN = "joint_limit_rad"
IK_POSITION_COLUMN = "ik_position_m"
IK_ROTATION_COLUMN = "ik_rotation_rad"
UNSTABLE_COLUMN = "unstable"

UNSTABLE_COST = 1.0e6
"""Cost of an unstable or unusable candidate: finite, far above any feature distance."""


def weighted_feature_cost(features: ArrayLike, reference: FeatureReference) -> F:
    """``(B,)`` ``sum_t w_t ||f_bt - r_t||_2 / sum_t w_t`` of features ``(B, T, k)`` against
    ``reference.reference`` ``(T, k)`` with ``reference.weights`` ``(T,)``. A row with a
    non-finite feature gets NaN. Raises :class:`BadInputError` on a shape mismatch or when the
    weights sum to 0."""
    f = np.asarray(features, dtype=np.float64)
    ref = reference.reference
    if f.ndim != 3 or f.shape[1:] != ref.shape:
        raise BadInputError(f"features must be (B, {ref.shape[0]}, {ref.shape[1]}) like the reference, got {f.shape}",
                            "the feature extractor must lay features out like reference.reference")
    total = float(np.sum(reference.weights))
    if not total > 0:
        raise BadInputError("the reference's weights sum to 0", "at least one time step must have a positive weight")
    distance = np.sqrt(np.sum((f - ref[None]) ** 2, axis=-1))  # (B, T)
    return distance @ reference.weights / total


@dataclass(frozen=True, eq=False)
class TwinEvaluation:
    """Everything one :meth:`TwinProblem.evaluate_detailed` call computed, for ``B`` candidates.

    ``evaluation`` what :meth:`TwinProblem.evaluate` returns; ``plan`` the joint targets
    (rows of non-finite candidates hold NaN); ``rollout`` the twin's report; ``features``
    ``(B, T, k)`` (NaN on unstable rows); ``feature_cost`` ``(B,)`` the weighted feature
    distance (NaN on unstable rows; ``evaluation.costs`` holds the penalty there);
    ``constraint_names`` the ``C`` violation columns.
    """

    evaluation: Evaluation
    plan: JointPlan
    rollout: RolloutBatch
    features: F
    feature_cost: F
    constraint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("features", "feature_cost"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def violation(self, name: str) -> F:
        """The violation column ``name`` ``(B,)``."""
        if name not in self.constraint_names:
            raise KeyError(f"no constraint column {name!r}; columns: {list(self.constraint_names)}")
        return self.evaluation.violations[:, self.constraint_names.index(name)]


def _concat_rollouts(parts: list[RolloutBatch]) -> RolloutBatch:
    if len(parts) == 1:
        return parts[0]
    fields = ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin", "unstable")
    return RolloutBatch(object_names=parts[0].object_names,
                        **{name: np.concatenate([getattr(p, name) for p in parts]) for name in fields})


class TwinProblem:
    """Trajectory optimization in a physics twin, as a :class:`~caster_core.protocols.Problem`
    (see the module docstring for the cost and the constraint columns).

    ``simulator`` must be loaded with the task's scene (its state when the problem is made is
    the start of every rollout; with ``restore_state`` it is snapshotted then and restored
    before each rollout). ``kinematics`` must drive the simulator's ``J`` joints; ``q_start``
    ``(J,)`` (default: its home) is where IK starts, the robot's configuration in that state.
    ``ik_options`` go to the IK solver. ``max_batch`` splits a batch into rollouts of at most
    that many rows (``None``: one rollout call). The problem holds no results between calls:
    :meth:`evaluate` returns costs and violations, :meth:`evaluate_detailed` also the plan and
    the rollout.
    """

    def __init__(
        self,
        *,
        parameterization: Parameterization,
        kinematics: RobotKinematics,
        simulator: Simulator,
        feature_extractor: FeatureExtractor,
        reference: FeatureReference,
        task: TaskSpec,
        q_start: ArrayLike | None = None,
        ik_tolerance_m: float = 0.005,
        ik_tolerance_rad: float = 0.05,
        ik_options: Mapping[str, Any] | None = None,
        joint_limit_tolerance_rad: float = 0.0,
        unstable_cost: float = UNSTABLE_COST,
        max_batch: int | None = None,
        restore_state: bool = True,
    ) -> None:
        if simulator.num_joints != kinematics.num_joints:
            raise BadInputError(
                f"the simulator drives {simulator.num_joints} joints, the kinematics {kinematics.num_joints}",
                "load the simulator with the task's scene and build the kinematics of the same robot",
            )
        if reference.reference.shape[0] != parameterization.num_frames:
            raise BadInputError(
                f"the reference has {reference.reference.shape[0]} time steps, the parameterization's clock "
                f"{parameterization.num_frames} frames",
                "fit the reference and the parameterization on the same clock",
            )
        if not float(np.sum(reference.weights)) > 0:
            raise BadInputError("the reference's weights sum to 0", "at least one time step must have a positive weight")
        for name, value in (("ik_tolerance_m", ik_tolerance_m), ("ik_tolerance_rad", ik_tolerance_rad),
                            ("joint_limit_tolerance_rad", joint_limit_tolerance_rad)):
            if not (math.isfinite(value) and value >= 0):
                raise BadInputError(f"TwinProblem: {name} must be finite and >= 0, got {value}", "see the defaults")
        if not (math.isfinite(unstable_cost) and unstable_cost > 0):
            raise BadInputError(f"TwinProblem: unstable_cost must be finite and > 0, got {unstable_cost}", "e.g. 1e6")
        if max_batch is not None and max_batch < 1:
            raise BadInputError(f"TwinProblem: max_batch must be >= 1 or None, got {max_batch}", "None = one rollout call")
        q0 = np.asarray(kinematics.home if q_start is None else q_start, dtype=np.float64)
        if q0.shape != (kinematics.num_joints,) or not np.all(np.isfinite(q0)):
            raise BadInputError(f"q_start must be ({kinematics.num_joints},) finite rad, got shape {q0.shape}",
                                "the robot's configuration in the simulator's state")
        names = tuple(simulator.object_names)
        self._parameterization = parameterization
        self._kinematics = kinematics
        self._simulator = simulator
        self._features = feature_extractor
        self._reference = reference
        self._task = task
        self._q_start = q0
        self._X_WB = np.asarray(task.scene.robot.base_pose, dtype=np.float64)
        self._ik_tolerance = (float(ik_tolerance_m), float(ik_tolerance_rad))
        self._ik_options = dict(ik_options or {})
        self._joint_tolerance = float(joint_limit_tolerance_rad)
        self._unstable_cost = float(unstable_cost)
        self._max_batch = max_batch
        self._object_names = names
        self._monitored = tuple(name for name in task.irrelevant if name in names)
        self._monitored_index = np.array([names.index(name) for name in self._monitored], dtype=np.int64)
        self._max_force = float(task.constraints.max_force_n)
        columns = [FORCE_COLUMN]
        if task.constraints.joint_limits:
            columns.append(JOINT_LIMIT_COLUMN)
        columns += [IK_POSITION_COLUMN, IK_ROTATION_COLUMN, UNSTABLE_COLUMN]
        self._columns = tuple(columns)
        self._state = simulator.snapshot() if restore_state else None

    # --- the Problem protocol ------------------------------------------------------------

    @property
    def dimension(self) -> int:
        """``D`` of the parameterization."""
        return self._parameterization.dimension

    @property
    def bounds(self) -> Bounds:
        """The parameterization's box bounds ``(D,)``."""
        return self._parameterization.bounds

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """Names of the ``C`` violation columns, in order."""
        return self._columns

    @property
    def monitored_objects(self) -> tuple[str, ...]:
        """The task's irrelevant objects whose contact force the twin reports (fixed objects
        are not reported and so not constrained)."""
        return self._monitored

    @property
    def parameterization(self) -> Parameterization:
        return self._parameterization

    def evaluate(self, candidates: NDArray[np.float64]) -> Evaluation:
        """Costs ``(B,)`` and violations ``(B, C)`` of candidates ``(B, D)``."""
        return self.evaluate_detailed(candidates).evaluation

    # --- the details ---------------------------------------------------------------------

    def evaluate_detailed(self, candidates: ArrayLike) -> TwinEvaluation:
        """:meth:`evaluate` with the joint plan, the rollout and the features, e.g. to save the
        chosen trajectory. Raises ``ValueError`` when the candidates are not ``(B, D)``;
        non-finite rows are not simulated (unstable, penalty cost)."""
        x = np.array(candidates, dtype=np.float64, copy=True)
        if x.ndim != 2 or x.shape[1] != self.dimension or x.shape[0] < 1:
            raise ValueError(f"twin problem: candidates must be (B, {self.dimension}) with B >= 1, got {x.shape}")
        B = x.shape[0]
        param = self._parameterization
        T, J = param.num_frames, self._kinematics.num_joints
        k = self._reference.reference.shape[1]
        rows = np.flatnonzero(np.all(np.isfinite(x), axis=1))

        q = np.full((B, T, J), np.nan)
        g = np.full((B, T), np.nan)
        tcp = np.full((B, T, 7), np.nan)
        ik_ok = np.zeros(B, dtype=bool)
        ik_m = np.full(B, np.nan)
        ik_rad = np.full(B, np.nan)
        M = len(self._object_names)
        poses = np.full((B, T, M, 7), np.nan)
        ee = np.full((B, T, 7), np.nan)
        joints = np.full((B, T, J), np.nan)
        force = np.full((B, M), np.nan)
        margin = np.full(B, np.nan)
        unstable = np.ones(B, dtype=bool)
        if rows.size:
            sub = param.joint_targets(x[rows], self._kinematics, self._X_WB, self._q_start, **self._ik_options)
            # The simulator's contract: finite targets within the joint limits, gripper in [0, 1].
            q[rows] = np.clip(sub.joint_targets, self._kinematics.lower, self._kinematics.upper)
            g[rows] = np.clip(sub.gripper_targets, 0.0, 1.0)
            tcp[rows], ik_ok[rows], ik_m[rows], ik_rad[rows] = sub.tcp_targets, sub.ik_success, sub.ik_error_m, sub.ik_error_rad
            rollout = self._rollout(q[rows], g[rows])
            poses[rows], ee[rows], joints[rows] = rollout.object_poses, rollout.ee_poses, rollout.joint_positions
            force[rows], margin[rows], unstable[rows] = rollout.peak_contact_force_n, rollout.joint_limit_margin, rollout.unstable
        unstable |= ~np.all(np.isfinite(poses), axis=(1, 2, 3))
        plan = JointPlan(joint_targets=q, gripper_targets=g, tcp_targets=tcp, ik_success=ik_ok, ik_error_m=ik_m, ik_error_rad=ik_rad)
        batch = RolloutBatch(object_names=self._object_names, object_poses=poses, ee_poses=ee, joint_positions=joints,
                             peak_contact_force_n=force, joint_limit_margin=margin, unstable=unstable)

        features = np.full((B, T, k), np.nan)
        feature_cost = np.full(B, np.nan)
        stable = np.flatnonzero(~unstable)
        if stable.size:
            f = np.asarray(self._features.features(poses[stable], self._object_names, self._reference), dtype=np.float64)
            if f.shape != (stable.size, T, k):
                raise BadInputError(f"the feature extractor returned {f.shape}, expected {(stable.size, T, k)}",
                                    "features must be laid out like the reference (B, T, k)")
            features[stable] = f
            feature_cost[stable] = weighted_feature_cost(f, self._reference)
        bad = ~np.isfinite(feature_cost)
        costs = np.where(bad, self._unstable_cost, feature_cost)
        violations = self._violations(force, margin, ik_m, ik_rad, bad)
        return TwinEvaluation(
            evaluation=Evaluation(costs=costs, violations=violations),
            plan=plan, rollout=batch, features=features, feature_cost=feature_cost, constraint_names=self._columns,
        )

    def _rollout(self, q: F, g: F) -> RolloutBatch:
        size = q.shape[0] if self._max_batch is None else self._max_batch
        parts = []
        for start in range(0, q.shape[0], size):
            if self._state is not None:
                self._simulator.restore(self._state)
            parts.append(self._simulator.rollout(q[start:start + size], g[start:start + size], self._parameterization.fps))
        rollout = _concat_rollouts(parts)
        if rollout.object_names != self._object_names or rollout.batch_size != q.shape[0] or rollout.num_steps != q.shape[1]:
            raise BadInputError(
                f"the simulator's rollout reports {rollout.batch_size} x {rollout.num_steps} frames of {list(rollout.object_names)}, "
                f"expected {q.shape[0]} x {q.shape[1]} of {list(self._object_names)}",
                "the simulator must keep the scene it had when the problem was made",
            )
        return rollout

    def _violations(self, force: F, margin: F, ik_m: F, ik_rad: F, bad: NDArray[np.bool_]) -> F:
        B = force.shape[0]
        columns: dict[str, F] = {}
        if self._monitored_index.size:
            over = np.max(force[:, self._monitored_index], axis=1) - self._max_force
            columns[FORCE_COLUMN] = np.maximum(np.nan_to_num(over, nan=0.0), 0.0)
        else:
            columns[FORCE_COLUMN] = np.zeros(B)
        columns[JOINT_LIMIT_COLUMN] = np.maximum(np.nan_to_num(-margin - self._joint_tolerance, nan=0.0), 0.0)
        tol_m, tol_rad = self._ik_tolerance
        columns[IK_POSITION_COLUMN] = np.maximum(np.nan_to_num(ik_m - tol_m, nan=0.0), 0.0)
        columns[IK_ROTATION_COLUMN] = np.maximum(np.nan_to_num(ik_rad - tol_rad, nan=0.0), 0.0)
        for name in (FORCE_COLUMN, JOINT_LIMIT_COLUMN):  # meaningless where the twin diverged
            columns[name][bad] = 0.0
        columns[UNSTABLE_COLUMN] = bad.astype(np.float64)
        return np.stack([columns[name] for name in self._columns], axis=1)
