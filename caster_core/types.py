"""Runtime data: small frozen dataclasses over numpy arrays.

Shapes use the letters of DESIGN.md section 2: ``B`` batch, ``T`` time, ``M`` objects, ``H, W``
image size, ``D`` decision-vector size. Images are ``uint8 (H, W, 3)`` RGB; depth is
``float32 (H, W)`` metres with 0 where unknown; poses over time are ``(..., 7)`` =
``[x, y, z, qw, qx, qy, qz]`` in the world frame ``W`` unless a name says otherwise.

Each type checks its shapes on construction, so a plugin that returns a malformed value fails
where it is made, not three stages later. Arrays are made read-only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import is_valid_pose
from caster_core.ranking import total_violation

__all__ = [
    "CameraIntrinsics",
    "Observation",
    "Video",
    "GroundTruth",
    "Verdict",
    "ObjectTrack",
    "Relation",
    "FeatureReference",
    "RolloutBatch",
    "Bounds",
    "Evaluation",
    "OptHistory",
    "OptResult",
]

DIMENSIONS = ("x", "y", "z", "rotation")


def _frozen(array: Any, dtype: Any | None = None) -> NDArray[Any]:
    """A read-only copy of ``array``; an array that is already read-only and owns its memory
    (a producer handing over frames it will not touch again) is taken as it is."""
    if (isinstance(array, np.ndarray) and not array.flags.writeable and array.flags.owndata
            and (dtype is None or array.dtype == np.dtype(dtype))):
        return array
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _frozen_mapping(mapping: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        _require(self.fx > 0 and self.fy > 0, "focal lengths must be positive")
        _require(self.width > 0 and self.height > 0, "image size must be positive")

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_fov(cls, width: int, height: int, fovy_rad: float) -> CameraIntrinsics:
        """Square pixels with vertical field of view ``fovy_rad``, centred principal point."""
        f = 0.5 * height / np.tan(0.5 * fovy_rad)
        return cls(fx=f, fy=f, cx=0.5 * width, cy=0.5 * height, width=width, height=height)


@dataclass(frozen=True, eq=False)
class Observation:
    """One RGB-D picture of the scene the robot sees.

    ``rgb`` ``uint8 (H, W, 3)``; ``depth`` ``float32 (H, W)`` metres (0 = unknown);
    ``X_WC`` ``(4, 4)`` camera pose in the world (OpenCV camera axes: x right, y down,
    z forward); ``segmentation`` optional ``int32 (H, W)`` object ids with ``labels`` mapping
    id -> object name.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    X_WC: NDArray[np.float64]
    segmentation: NDArray[np.int32] | None = None
    labels: Mapping[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        rgb = _frozen(self.rgb, np.uint8)
        _require(rgb.ndim == 3 and rgb.shape[2] == 3, f"rgb must be (H, W, 3), got {rgb.shape}")
        H, W = rgb.shape[:2]
        _require(
            (W, H) == (self.intrinsics.width, self.intrinsics.height),
            f"rgb is {W}x{H} but intrinsics say {self.intrinsics.width}x{self.intrinsics.height}; the observation is "
            "the calibrated picture: bring a video of another size to it with "
            "caster_core.standardize.standardize_video(..., space_mode='stretch')",
        )
        depth = _frozen(self.depth, np.float32)
        _require(depth.shape == (H, W), f"depth must be {(H, W)}, got {depth.shape}")
        X_WC = _frozen(self.X_WC, np.float64)
        _require(X_WC.shape == (4, 4), f"X_WC must be (4, 4), got {X_WC.shape}")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "X_WC", X_WC)
        if self.segmentation is not None:
            seg = _frozen(self.segmentation, np.int32)
            _require(seg.shape == (H, W), f"segmentation must be {(H, W)}, got {seg.shape}")
            object.__setattr__(self, "segmentation", seg)
        object.__setattr__(self, "labels", _frozen_mapping(self.labels))


@dataclass(frozen=True, eq=False)
class Video:
    """A video of the task: ``frames`` ``uint8 (T, H, W, 3)`` at ``fps``.

    ``depth`` is optional ``float32 (T, H, W)`` metres; ``provenance`` records where the video
    came from (generator, model, settings, seed, timings) as JSON-compatible values.
    """

    frames: NDArray[np.uint8]
    fps: float
    depth: NDArray[np.float32] | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        frames = _frozen(self.frames, np.uint8)
        _require(
            frames.ndim == 4 and frames.shape[3] == 3 and frames.shape[0] > 0,
            f"frames must be (T, H, W, 3) with T > 0, got {frames.shape}",
        )
        _require(self.fps > 0, f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "frames", frames)
        if self.depth is not None:
            depth = _frozen(self.depth, np.float32)
            _require(depth.shape == frames.shape[:3], f"depth must be {frames.shape[:3]}, got {depth.shape}")
            object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "provenance", _frozen_mapping(self.provenance))

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return int(self.frames.shape[2]), int(self.frames.shape[1])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def times_s(self) -> NDArray[np.float64]:
        """Frame times ``(T,)`` in seconds from the first frame."""
        return np.arange(self.num_frames) / self.fps


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """What really happens in a synthetic video, for evaluation only; never part of a
    :class:`Video` (trackers and validators must not see it).

    ``object_names`` the ``M`` objects of ``object_poses`` ``(T, M, 7)`` (``X_WO`` in ``W``, as
    shown in the frames); ``nominal_poses`` ``(T, M, 7)`` the same motion before the error model;
    ``hand_poses`` ``(T, 7)`` the hand (occluder) palm frame in ``W`` with ``hand_visible``
    ``bool (T,)``; ``error_flags`` label -> ``bool (T,)`` frames where that error shows;
    ``knobs`` the error-model settings used; ``wrong_goal`` true when the video shows the task
    failed on purpose; ``metadata`` JSON-compatible details (strategy, sampled events).
    """

    object_names: tuple[str, ...]
    object_poses: NDArray[np.float64]
    nominal_poses: NDArray[np.float64]
    hand_poses: NDArray[np.float64]
    hand_visible: NDArray[np.bool_]
    error_flags: Mapping[str, NDArray[np.bool_]]
    knobs: Mapping[str, Any]
    wrong_goal: bool
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = tuple(self.object_names)
        poses = _frozen(self.object_poses, np.float64)
        _require(poses.ndim == 3 and poses.shape[1:] == (len(names), 7), f"object_poses must be (T, {len(names)}, 7), got {poses.shape}")
        T = poses.shape[0]
        nominal = _frozen(self.nominal_poses, np.float64)
        _require(nominal.shape == poses.shape, f"nominal_poses must be {poses.shape}, got {nominal.shape}")
        hand = _frozen(self.hand_poses, np.float64)
        _require(hand.shape == (T, 7), f"hand_poses must be ({T}, 7), got {hand.shape}")
        visible = _frozen(self.hand_visible, np.bool_)
        _require(visible.shape == (T,), f"hand_visible must be ({T},), got {visible.shape}")
        flags = {}
        for label, value in dict(self.error_flags).items():
            flag = _frozen(value, np.bool_)
            _require(flag.shape == (T,), f"error_flags[{label!r}] must be ({T},), got {flag.shape}")
            flags[str(label)] = flag
        for name, value in [("object_names", names), ("object_poses", poses), ("nominal_poses", nominal),
                            ("hand_poses", hand), ("hand_visible", visible)]:
            object.__setattr__(self, name, value)
        object.__setattr__(self, "error_flags", _frozen_mapping(flags))
        object.__setattr__(self, "knobs", _frozen_mapping(self.knobs))
        object.__setattr__(self, "wrong_goal", bool(self.wrong_goal))
        object.__setattr__(self, "metadata", _frozen_mapping(self.metadata))

    @property
    def num_frames(self) -> int:
        return int(self.object_poses.shape[0])


@dataclass(frozen=True)
class Verdict:
    """A validator's judgement of one video: ``score`` in [0, 1], ``passed``, and why."""

    score: float
    passed: bool
    reasons: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _require(0.0 <= self.score <= 1.0, f"score must be in [0, 1], got {self.score}")
        object.__setattr__(self, "reasons", tuple(self.reasons))


@dataclass(frozen=True, eq=False)
class ObjectTrack:
    """One object's motion in a video: ``poses_W`` ``(T, 7)`` in the world frame, on the video
    clock; ``visibility`` ``bool (T,)``; ``confidence`` ``float (T,)`` in [0, 1]."""

    poses_W: NDArray[np.float64]
    visibility: NDArray[np.bool_]
    confidence: NDArray[np.float64]

    def __post_init__(self) -> None:
        poses = _frozen(self.poses_W, np.float64)
        _require(poses.ndim == 2 and poses.shape[1] == 7, f"poses_W must be (T, 7), got {poses.shape}")
        _require(is_valid_pose(poses), "poses_W must be finite with unit quaternions")
        T = poses.shape[0]
        visibility = _frozen(self.visibility, np.bool_)
        confidence = _frozen(self.confidence, np.float64)
        _require(visibility.shape == (T,), f"visibility must be ({T},), got {visibility.shape}")
        _require(confidence.shape == (T,), f"confidence must be ({T},), got {confidence.shape}")
        _require(bool(np.all((confidence >= 0) & (confidence <= 1))), "confidence must be in [0, 1]")
        object.__setattr__(self, "poses_W", poses)
        object.__setattr__(self, "visibility", visibility)
        object.__setattr__(self, "confidence", confidence)

    @property
    def num_frames(self) -> int:
        return int(self.poses_W.shape[0])


@dataclass(frozen=True)
class Relation:
    """A task-relevant relation: the pose of ``target`` relative to ``context`` (``None`` = the
    world frame), compared only along ``dimensions`` (a subset of x, y, z, rotation)."""

    target: str
    context: str | None = None
    dimensions: tuple[str, ...] = DIMENSIONS

    def __post_init__(self) -> None:
        dims = tuple(self.dimensions)
        unknown = sorted(set(dims) - set(DIMENSIONS))
        _require(not unknown, f"unknown relation dimensions {unknown}; use {list(DIMENSIONS)}")
        _require(len(dims) > 0 and len(set(dims)) == len(dims), "dimensions must be non-empty and unique")
        object.__setattr__(self, "dimensions", dims)


@dataclass(frozen=True, eq=False)
class FeatureReference:
    """What trajectories are matched against: ``reference`` ``(T, k)`` feature values on the
    video clock, per-time ``weights`` ``(T,)`` >= 0, and the ``relations`` the k features come
    from (the extractor documents the layout)."""

    reference: NDArray[np.float64]
    weights: NDArray[np.float64]
    relations: tuple[Relation, ...]
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ref = _frozen(self.reference, np.float64)
        _require(ref.ndim == 2, f"reference must be (T, k), got {ref.shape}")
        weights = _frozen(self.weights, np.float64)
        _require(weights.shape == ref.shape[:1], f"weights must be ({ref.shape[0]},), got {weights.shape}")
        _require(bool(np.all(np.isfinite(ref))), "reference must be finite")
        _require(bool(np.all(weights >= 0) and np.all(np.isfinite(weights))), "weights must be finite and >= 0")
        object.__setattr__(self, "reference", ref)
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "relations", tuple(self.relations))
        object.__setattr__(self, "metadata", _frozen_mapping(self.metadata))


@dataclass(frozen=True, eq=False)
class RolloutBatch:
    """What a batched simulator rollout reports, on the video clock.

    ``object_poses`` ``(B, T, M, 7)`` world poses of the ``object_names``; ``ee_poses``
    ``(B, T, 7)`` tool-centre-point poses; ``joint_positions`` ``(B, T, J)`` rad;
    ``peak_contact_force_n`` ``(B, M)`` largest contact force (N) between each object and the
    robot or whatever the robot holds; ``joint_limit_margin`` ``(B,)`` smallest distance (rad)
    to a joint limit over the rollout, negative when a limit was violated; ``unstable`` ``(B,)``
    true where the physics diverged (NaN, explosion); those rows hold no meaningful values.
    """

    object_names: tuple[str, ...]
    object_poses: NDArray[np.float64]
    ee_poses: NDArray[np.float64]
    joint_positions: NDArray[np.float64]
    peak_contact_force_n: NDArray[np.float64]
    joint_limit_margin: NDArray[np.float64]
    unstable: NDArray[np.bool_]

    def __post_init__(self) -> None:
        names = tuple(self.object_names)
        obj = _frozen(self.object_poses, np.float64)
        _require(obj.ndim == 4 and obj.shape[2:] == (len(names), 7), f"object_poses must be (B, T, {len(names)}, 7), got {obj.shape}")
        B, T = obj.shape[:2]
        ee = _frozen(self.ee_poses, np.float64)
        _require(ee.shape == (B, T, 7), f"ee_poses must be {(B, T, 7)}, got {ee.shape}")
        q = _frozen(self.joint_positions, np.float64)
        _require(q.ndim == 3 and q.shape[:2] == (B, T), f"joint_positions must be ({B}, {T}, J), got {q.shape}")
        force = _frozen(self.peak_contact_force_n, np.float64)
        _require(force.shape == (B, len(names)), f"peak_contact_force_n must be {(B, len(names))}, got {force.shape}")
        margin = _frozen(self.joint_limit_margin, np.float64)
        _require(margin.shape == (B,), f"joint_limit_margin must be ({B},), got {margin.shape}")
        unstable = _frozen(self.unstable, np.bool_)
        _require(unstable.shape == (B,), f"unstable must be ({B},), got {unstable.shape}")
        for name, value in [("object_names", names), ("object_poses", obj), ("ee_poses", ee),
                            ("joint_positions", q), ("peak_contact_force_n", force),
                            ("joint_limit_margin", margin), ("unstable", unstable)]:
            object.__setattr__(self, name, value)

    @property
    def batch_size(self) -> int:
        return int(self.object_poses.shape[0])

    @property
    def num_steps(self) -> int:
        return int(self.object_poses.shape[1])


@dataclass(frozen=True, eq=False)
class Bounds:
    """Box bounds ``lower <= x <= upper`` on a decision vector ``(D,)``."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def __post_init__(self) -> None:
        lower = _frozen(self.lower, np.float64)
        upper = _frozen(self.upper, np.float64)
        _require(lower.ndim == 1 and lower.shape == upper.shape, "lower and upper must be (D,) of one size")
        _require(bool(np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))), "bounds must be finite")
        _require(bool(np.all(lower <= upper)), "lower must not exceed upper")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def dimension(self) -> int:
        return int(self.lower.shape[0])

    def clip(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.clip(x, self.lower, self.upper)

    def contains(self, x: NDArray[np.float64]) -> bool:
        return bool(np.all((x >= self.lower) & (x <= self.upper)))


@dataclass(frozen=True, eq=False)
class Evaluation:
    """A problem's answer for a batch of candidates: ``costs`` ``(B,)`` and ``violations``
    ``(B, C)`` with one column per constraint, 0 where satisfied and > 0 by how much it is
    violated (in that constraint's unit). ``C`` may be 0."""

    costs: NDArray[np.float64]
    violations: NDArray[np.float64]

    def __post_init__(self) -> None:
        costs = _frozen(self.costs, np.float64)
        _require(costs.ndim == 1, f"costs must be (B,), got {costs.shape}")
        violations = _frozen(self.violations, np.float64)
        if violations.ndim == 1 and violations.size == 0:
            violations = _frozen(np.zeros((costs.shape[0], 0)))
        _require(
            violations.ndim == 2 and violations.shape[0] == costs.shape[0],
            f"violations must be ({costs.shape[0]}, C), got {violations.shape}",
        )
        _require(bool(np.all(violations >= 0)), "violations must be >= 0 (0 = satisfied)")
        object.__setattr__(self, "costs", costs)
        object.__setattr__(self, "violations", violations)

    @property
    def total_violation(self) -> NDArray[np.float64]:
        """``(B,)`` sum of the violations; NaN costs count as infinitely infeasible."""
        return total_violation(self.costs, self.violations)

    @property
    def feasible(self) -> NDArray[np.bool_]:
        return self.total_violation == 0.0


@dataclass(frozen=True, eq=False)
class OptHistory:
    """Per-iteration statistics ``(I,)`` of an optimizer run, iteration 0 being the first:
    ``best_cost``/``best_violation`` of the best candidate so far (feasible-first), ``mean_cost``
    over the iteration's finite costs, ``feasible_fraction`` of the iteration's candidates, and
    ``evaluations``, the running total of candidates evaluated."""

    best_cost: NDArray[np.float64]
    best_violation: NDArray[np.float64]
    mean_cost: NDArray[np.float64]
    feasible_fraction: NDArray[np.float64]
    evaluations: NDArray[np.int64]

    def __post_init__(self) -> None:
        n = np.asarray(self.best_cost).shape
        for name in ("best_cost", "best_violation", "mean_cost", "feasible_fraction", "evaluations"):
            value = _frozen(getattr(self, name), np.int64 if name == "evaluations" else np.float64)
            _require(value.ndim == 1 and value.shape == n, f"history.{name} must be {n}, got {value.shape}")
            object.__setattr__(self, name, value)

    @property
    def num_iterations(self) -> int:
        return int(self.best_cost.shape[0])


@dataclass(frozen=True, eq=False)
class OptResult:
    """An optimizer's result: the final ``population`` ``(N, D)``, sorted best first by
    :func:`caster_core.ranking.rank_order`, with ``costs`` ``(N,)`` and total ``violations``
    ``(N,)``; the ``best`` candidate ``(D,)`` seen in the whole run (feasible before
    infeasible, then lowest cost) with its cost and violation; and the per-iteration
    ``history``."""

    population: NDArray[np.float64]
    costs: NDArray[np.float64]
    violations: NDArray[np.float64]
    best: NDArray[np.float64]
    best_cost: float
    best_violation: float
    history: OptHistory

    def __post_init__(self) -> None:
        pop = _frozen(self.population, np.float64)
        _require(pop.ndim == 2 and pop.shape[0] > 0, f"population must be (N, D), got {pop.shape}")
        N, D = pop.shape
        costs = _frozen(self.costs, np.float64)
        violations = _frozen(self.violations, np.float64)
        best = _frozen(self.best, np.float64)
        _require(costs.shape == (N,), f"costs must be ({N},), got {costs.shape}")
        _require(violations.shape == (N,), f"violations must be ({N},), got {violations.shape}")
        _require(best.shape == (D,), f"best must be ({D},), got {best.shape}")
        for name, value in [("population", pop), ("costs", costs), ("violations", violations), ("best", best)]:
            object.__setattr__(self, name, value)
        object.__setattr__(self, "best_cost", float(self.best_cost))
        object.__setattr__(self, "best_violation", float(self.best_violation))
