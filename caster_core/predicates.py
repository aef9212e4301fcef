"""Success predicates: declarative judgements of where a rollout left the objects.

A predicate is a small pydantic model tagged by ``type`` (a discriminated union, so a task
YAML writes ``success: {type: inside, object: banana, container: pan}``), composed with
``all``, ``any`` and ``not``. :func:`evaluate` judges a batch of object trajectories
``(B, T, M, 7)`` in ``W`` (and, for ``max_force``, the peak contact forces ``(B, M)``) and
returns a :class:`SuccessReport`: one bool per row and, for every failing row, the failing
sub-predicates with their numbers.

When: a predicate with an ``at`` field holds at the last frame (``final``, the default), at
some frame (``any``) or at every frame (``all``). ``trace_matches`` and ``max_force`` judge
the whole rollout and have no ``at``. A composite combines its children's verdicts, each
reached at its own ``at``.

"Centre" means an object's centre of mass (uniform density over its convex parts); for
primitives and containers that is near the frame origin. Bounding boxes are the axis-aligned
boxes in ``W`` of an object's convex parts at its pose. Containers' cavities come from
:mod:`caster_core.cavities`. Pose math goes through :mod:`caster_core.geometry`.
"""

from __future__ import annotations

import abc
import difflib
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    normalize_quat,
    quat_angle,
    quat_conjugate,
    quat_multiply,
    quat_to_matrix,
    transform_points,
)
from caster_core.scene import FieldError, SceneSpec
from caster_core.specbase import StrictModel, Vec3

if TYPE_CHECKING:
    from caster_core.specs import TaskSpec
    from caster_core.types import RolloutBatch

F = NDArray[np.float64]
B_ = NDArray[np.bool_]

At = Literal["final", "any", "all"]
AT_DESCRIPTION = "When it must hold: final = at the last frame; any = at some frame; all = at every frame."
Quat = Annotated[
    tuple[float, float, float, float], Field(description="[qw, qx, qy, qz], a scalar-first unit quaternion")
]


def _cm(metres: float) -> str:
    return f"{metres * 100:.1f} cm"


# --- evaluation context ---------------------------------------------------------------------------


@dataclass(eq=False)
class _Context:
    """What the predicates read: the task, the poses ``(B, T, M, 7)`` of ``names`` in ``W``,
    the peak forces ``(B, M)`` or None, the robot's TCP poses ``(B, T, 7)`` or None, and
    per-object geometry computed once."""

    task: TaskSpec
    names: tuple[str, ...]
    poses: F
    forces: F | None
    tcp: F | None = None
    index: dict[str, int] = field(default_factory=dict)
    _parts: dict[str, tuple] = field(default_factory=dict)
    _com: dict[str, F] = field(default_factory=dict)
    _cavity: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.index = {name: i for i, name in enumerate(self.names)}

    @property
    def scene(self) -> SceneSpec:
        return self.task.scene

    @property
    def batch(self) -> int:
        return int(self.poses.shape[0])

    @property
    def steps(self) -> int:
        return int(self.poses.shape[1])

    def pose(self, name: str, frames: NDArray[np.int64]) -> F:
        """``X_WO`` ``(B, T', 7)`` of object ``name`` at ``frames``."""
        return self.poses[:, frames, self.index[name]]

    def parts(self, name: str) -> tuple:
        if name not in self._parts:
            from caster_core.shapes import object_parts

            self._parts[name] = object_parts(self.scene.object(name))
        return self._parts[name]

    def com(self, name: str) -> F:
        """Centre of mass ``(3,)`` of object ``name`` in its frame ``O``."""
        if name not in self._com:
            from caster_core.shapes import mass_properties

            self._com[name] = np.asarray(mass_properties(self.parts(name))[1], float)
        return self._com[name]

    def centre(self, name: str, frames: NDArray[np.int64]) -> F:
        """Centre of mass ``(B, T', 3)`` of object ``name`` in ``W`` at ``frames``."""
        return transform_points(self.pose(name, frames), self.com(name)[None])[..., 0, :]

    def cavity(self, name: str):  # noqa: ANN201 - caster_core.cavities.Cavity
        if name not in self._cavity:
            from caster_core.cavities import container_cavity

            self._cavity[name] = container_cavity(self.scene.object(name))
        return self._cavity[name]

    def aabb(self, name: str, frames: NDArray[np.int64]) -> tuple[F, F]:
        """Lower and upper corners ``(B, T', 3)`` in ``W`` of object ``name``'s parts."""
        return batched_aabb(self.parts(name), self.pose(name, frames))

    def frame_label(self, t: int) -> str:
        return f"frame {t} ({t / self.task.clock.fps:.2f} s)"


def batched_aabb(parts: Sequence, X_WO: F) -> tuple[F, F]:
    """Lower and upper corners ``(..., 3)`` in ``W`` of convex ``parts`` (object frame) on an
    object at poses ``X_WO`` ``(..., 7)``; the batched form of :func:`caster_core.shapes.part_aabb`."""
    X_WO = np.asarray(X_WO, float)
    lows, highs = [], []
    for part in parts:
        X_WP = compose_poses(X_WO, np.broadcast_to(np.asarray(part.X_OP, float), X_WO.shape))
        R, t = quat_to_matrix(X_WP[..., 3:]), X_WP[..., :3]
        s = part.size
        if part.kind == "mesh":
            points = transform_points(X_WP, part.vertices)
            lows.append(points.min(axis=-2))
            highs.append(points.max(axis=-2))
            continue
        if part.kind == "box":
            half = np.abs(R) @ (0.5 * np.asarray(s))
        elif part.kind == "sphere":
            half = np.full(t.shape, s[0])
        elif part.kind == "ellipsoid":
            half = np.sqrt((R * R) @ (np.asarray(s) ** 2))
        else:  # cylinder or capsule along the part's z
            axis = R[..., :, 2]
            half = np.abs(axis) * 0.5 * s[1]
            half = half + (s[0] * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0)) if part.kind == "cylinder" else s[0])
        lows.append(t - half)
        highs.append(t + half)
    return np.min(lows, axis=0), np.max(highs, axis=0)


# --- the base classes -------------------------------------------------------------------------------


Reasons = list[list[str]]


class _Predicate(StrictModel):
    """Base of every predicate. ``_object_fields`` name the fields that hold object names
    (a name, a tuple of names, or null)."""

    _object_fields: ClassVar[tuple[str, ...]] = ()

    def label(self) -> str:
        """Short name with its objects, e.g. ``inside(banana, pan)``."""
        names = []
        for f in self._object_fields:
            value = getattr(self, f)
            if isinstance(value, str):
                names.append(value)
            elif value:
                names.append("[" + ", ".join(value) + "]")
        return f"{self.type}({', '.join(names)})"  # type: ignore[attr-defined]

    def children(self) -> Iterator[tuple[tuple[str | int, ...], _Predicate]]:
        """Sub-predicates with their location relative to this one."""
        return iter(())

    def object_refs(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        """``(location, object name)`` of every object this predicate (not its children) reads."""
        for f in self._object_fields:
            value = getattr(self, f)
            if isinstance(value, str):
                yield (f,), value
            elif value:
                for i, name in enumerate(value):
                    yield (f, i), name

    def problems(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        """``(location, reason)`` for every way this predicate (not its children) does not fit
        the task's scene, beyond unknown object names."""
        return iter(())

    def needed_objects(self, task: TaskSpec) -> list[str]:
        """Every object name the evaluation reads, children included."""
        names = [name for _, name in self.object_refs(task)]
        for _, child in self.children():
            names += child.needed_objects(task)
        return names

    @abc.abstractmethod
    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        """Verdicts ``(B,)`` and, per row, the reasons it failed (empty when it passed)."""


@dataclass(frozen=True, eq=False)
class _Frames:
    """A timed predicate at the frames it was asked about: ``ok`` ``(B, T')``, ``badness``
    ``(B, T')`` (lower is closer to holding) and ``describe(b, j)``, the failure at row ``b``
    and frame index ``j``."""

    ok: B_
    badness: F
    describe: Callable[[int, int], str]


class _Timed(_Predicate):
    """A predicate judged per frame, reduced over time by ``at``."""

    @abc.abstractmethod
    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        """The predicate at each of ``frames`` (indices into the rollout's ``T``)."""

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        at = self.at  # type: ignore[attr-defined]
        frames = np.array([ctx.steps - 1]) if at == "final" else np.arange(ctx.steps)
        result = self.frames(ctx, frames)
        ok = np.asarray(result.ok, bool)
        passed = ok[:, 0] if at == "final" else (ok.all(axis=1) if at == "all" else ok.any(axis=1))
        reasons: Reasons = [[] for _ in range(ctx.batch)]
        label = self.label()
        for b in np.flatnonzero(~passed):
            if at == "final":
                reasons[b].append(f"{label}: {result.describe(b, 0)}")
            elif at == "all":
                j = int(np.argmax(~ok[b]))
                reasons[b].append(f"{label}: {result.describe(b, j)} at {ctx.frame_label(int(frames[j]))}")
            else:
                j = int(np.argmin(result.badness[b]))
                reasons[b].append(f"{label}: never held (closest at {ctx.frame_label(int(frames[j]))}: {result.describe(b, j)})")
        return passed, reasons


def _worst(parts: Sequence[tuple[F, Callable[[float], str]]]) -> tuple[F, Callable[[int, int], str]]:
    """Combine named excesses ``(B, T')`` (> 0 = failing by that much): the badness is their
    maximum, the description that of the worst."""
    stack = np.stack([p[0] for p in parts])

    def describe(b: int, j: int) -> str:
        k = int(np.argmax(stack[:, b, j]))
        return parts[k][1](float(stack[k, b, j]))

    return stack.max(axis=0), describe


# --- spatial predicates ------------------------------------------------------------------------------


class InsidePredicate(_Timed):
    """``object``'s centre lies in ``container``'s cavity: within its wall, above its floor and
    at most ``above_rim_m`` above its rim. The container must be a container shape (pan,
    bowl, bucket, basket, tray, toaster) or a mesh (whose cavity is its bounding box)."""

    type: Literal["inside"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="The object that must be inside.")
    container: str = Field(min_length=1, description="The container object.")
    above_rim_m: float = Field(
        default=0.0, description="How far above the rim the centre may be and still count (m); raise it for shallow trays."
    )
    tolerance_m: float = Field(default=0.0, ge=0, description="How far outside the wall or below the floor still counts (m).")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object", "container")

    def problems(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        yield from _cavity_problem(task, self.container, ("container",))

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        p_W = ctx.centre(self.object, frames)
        p_C = transform_points(invert_pose(ctx.pose(self.container, frames)), p_W[..., None, :])[..., 0, :]
        wall, rim, floor = ctx.cavity(self.container).excess(p_C, self.above_rim_m)
        tol = self.tolerance_m
        badness, describe = _worst([
            (wall - tol, lambda v: f"centre {_cm(v + tol)} outside the rim"),
            (rim, lambda v: f"centre {_cm(v + self.above_rim_m)} above the rim"),
            (floor - tol, lambda v: f"centre {_cm(v + tol)} below the floor"),
        ])
        return _Frames(badness <= 1e-9, badness, describe)


def _cavity_problem(task: TaskSpec, name: str, loc: tuple[str | int, ...]) -> Iterator[tuple[tuple[str | int, ...], str]]:
    from caster_core.cavities import CAVITY_TYPES

    try:
        obj = task.scene.object(name)
    except KeyError:
        return
    if obj.shape.type not in CAVITY_TYPES:
        yield loc, (f"'{name}' is a {obj.shape.type}, which has no cavity (containers: {', '.join(CAVITY_TYPES)}); "
                    "use on_top or near_pose for it")


def _max_gap() -> Any:
    return Field(default=0.01, ge=0, description="Largest gap between the object's bottom and the support's top (m).")


def _max_sink() -> Any:
    return Field(default=0.005, ge=0,
                 description="How far the object's bottom may sit below the support's top (m): contact and box slack.")


def _overhang() -> Any:
    return Field(default=0.0,
                 description="How far beyond the support's footprint the object's centre may be (m); negative = must be that far in.")


class _Support(Protocol):
    max_gap_m: float
    max_sink_m: float
    overhang_m: float


def _on_top(ctx: _Context, spec: _Support, obj: str, support: str, frames: NDArray[np.int64]) -> tuple[F, Callable[[int, int], str]]:
    low_o, _ = ctx.aabb(obj, frames)
    low_s, high_s = ctx.aabb(support, frames)
    centre = ctx.centre(obj, frames)
    gap = low_o[..., 2] - high_s[..., 2]
    beyond = np.maximum(np.maximum(low_s[..., 0] - centre[..., 0], centre[..., 0] - high_s[..., 0]),
                        np.maximum(low_s[..., 1] - centre[..., 1], centre[..., 1] - high_s[..., 1]))
    return _worst([
        (gap - spec.max_gap_m, lambda v: f"{_cm(v + spec.max_gap_m)} above '{support}' (gap limit {_cm(spec.max_gap_m)})"),
        (-gap - spec.max_sink_m, lambda v: f"bottom {_cm(v + spec.max_sink_m)} below the top of '{support}'"),
        (beyond - spec.overhang_m, lambda v: f"centre {_cm(v + spec.overhang_m)} beyond the edge of '{support}'"),
    ])


class OnTopPredicate(_Timed):
    """``object`` rests on ``support``: the bottom of its bounding box is within
    ``[-max_sink_m, max_gap_m]`` of the top of the support's, and its centre is over the
    support's footprint (its bounding box in x, y, widened by ``overhang_m``)."""

    type: Literal["on_top"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="The object on top.")
    support: str = Field(min_length=1, description="The object it rests on.")
    max_gap_m: float = _max_gap()
    max_sink_m: float = _max_sink()
    overhang_m: float = _overhang()
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object", "support")

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        badness, describe = _on_top(ctx, self, self.object, self.support, frames)
        return _Frames(badness <= 1e-9, badness, describe)


class StackedPredicate(_Timed):
    """``objects`` form a stack in that order: each ``on_top`` of the one before (same
    tolerances for every pair)."""

    type: Literal["stacked"] = Field(description="Predicate tag.")
    objects: tuple[str, ...] = Field(min_length=2, description="Bottom first: objects[i + 1] rests on objects[i].")
    max_gap_m: float = _max_gap()
    max_sink_m: float = _max_sink()
    overhang_m: float = _overhang()
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("objects",)

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        pairs = [_on_top(ctx, self, top, bottom, frames) for bottom, top in zip(self.objects, self.objects[1:])]
        stack = np.stack([p[0] for p in pairs])

        def describe(b: int, j: int) -> str:
            k = int(np.argmax(stack[:, b, j] > 1e-9))
            return f"'{self.objects[k + 1]}' on '{self.objects[k]}': {pairs[k][1](b, j)}"

        badness = stack.max(axis=0)
        return _Frames(badness <= 1e-9, badness, describe)


class UprightPredicate(_Timed):
    """``axis`` of ``object`` (its z axis by default) points within ``max_tilt_deg`` of world +z."""

    type: Literal["upright"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="The object that must stand upright.")
    max_tilt_deg: float = Field(default=10.0, gt=0, le=180, description="Largest angle between the axis and world +z (deg).")
    axis: Vec3 = Field(default=(0.0, 0.0, 1.0), description="The object's up axis in its own frame (normalized when used).")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object",)

    @model_validator(mode="after")
    def _axis(self) -> UprightPredicate:
        if math.hypot(*self.axis) < 1e-9:
            raise FieldError(("axis",), "the axis must not be zero")
        return self

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        axis = np.asarray(self.axis, float) / math.hypot(*self.axis)
        up = quat_to_matrix(ctx.pose(self.object, frames)[..., 3:]) @ axis
        tilt = np.degrees(np.arccos(np.clip(up[..., 2], -1.0, 1.0)))

        def describe(b: int, j: int) -> str:
            return f"tilted {tilt[b, j]:.1f}° from vertical (limit {self.max_tilt_deg:g}°)"

        return _Frames(tilt <= self.max_tilt_deg, tilt - self.max_tilt_deg, describe)


class NearPosePredicate(_Timed):
    """``object``'s origin is within ``tolerance_m`` of ``position`` (only along ``axes``)
    and, when ``rotation`` is given, its orientation within ``rotation_tolerance_deg`` of it;
    both in ``W``, or in ``relative_to``'s frame when that is given."""

    type: Literal["near_pose"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="The object whose pose is judged.")
    position: Vec3 = Field(description="Target position of the object's origin (m), in W or in relative_to's frame.")
    tolerance_m: float = Field(default=0.02, gt=0, description="Largest distance from the target position (m).")
    axes: tuple[Literal["x", "y", "z"], ...] = Field(
        default=("x", "y", "z"), min_length=1, description="Which position components count."
    )
    rotation: Quat | None = Field(default=None, description="Target orientation [qw, qx, qy, qz]; null = any orientation.")
    rotation_tolerance_deg: float = Field(default=15.0, gt=0, le=180, description="Largest angle from the target orientation (deg).")
    relative_to: str | None = Field(default=None, description="Object whose frame the target is in; null = the world frame W.")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object", "relative_to")

    @model_validator(mode="after")
    def _unit(self) -> NearPosePredicate:
        if self.rotation is not None and abs(math.hypot(*self.rotation) - 1.0) > 1e-3:
            raise FieldError(("rotation",), "the quaternion [qw, qx, qy, qz] must have unit length")
        return self

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        X = ctx.pose(self.object, frames)
        if self.relative_to is not None:
            X = compose_poses(invert_pose(ctx.pose(self.relative_to, frames)), X)
        dims = ["xyz".index(a) for a in self.axes]
        offset = X[..., dims] - np.asarray(self.position, float)[dims]
        distance = np.linalg.norm(offset, axis=-1)
        frame = f"'{self.relative_to}'" if self.relative_to else "W"
        parts = [(distance - self.tolerance_m,
                  lambda v: f"{_cm(v + self.tolerance_m)} from the target position in {frame} (tolerance {_cm(self.tolerance_m)})")]
        if self.rotation is not None:
            angle = np.degrees(quat_angle(X[..., 3:], np.asarray(self.rotation, float)))
            parts.append((np.radians(angle - self.rotation_tolerance_deg),
                          lambda v: f"{math.degrees(v) + self.rotation_tolerance_deg:.1f}° from the target orientation "
                                    f"(tolerance {self.rotation_tolerance_deg:g}°)"))
        badness, describe = _worst(parts)
        return _Frames(badness <= 1e-9, badness, describe)


class PouredFractionPredicate(_Timed):
    """At least ``min_fraction`` of particle group ``group``'s spheres have their centre in
    ``vessel``'s cavity (as ``inside`` judges it)."""

    type: Literal["poured_fraction"] = Field(description="Predicate tag.")
    group: str = Field(min_length=1, description="Particle group of the scene (its spheres are <group>_<i>).")
    vessel: str = Field(min_length=1, description="The container the particles must end in.")
    min_fraction: float = Field(default=0.8, gt=0, le=1, description="Smallest share of the group's spheres inside (0..1].")
    above_rim_m: float = Field(default=0.0, description="How far above the rim a centre may be and still count (m).")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("vessel",)

    def label(self) -> str:
        return f"poured_fraction({self.group} -> {self.vessel})"

    def object_refs(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        yield from super().object_refs(task)
        if self.group in {g.name for g in task.scene.particles}:
            for name in task.scene.particle_names(self.group):
                yield ("group",), name

    def problems(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        groups = [g.name for g in task.scene.particles]
        if self.group not in groups:
            close = difflib.get_close_matches(self.group, groups, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else (f" (groups: {groups})" if groups else " (the scene has no particles)")
            yield ("group",), f"no particle group named '{self.group}'{hint}"
        yield from _cavity_problem(task, self.vessel, ("vessel",))

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        idx = [ctx.index[name] for name in ctx.scene.particle_names(self.group)]
        centres = ctx.poses[:, frames][:, :, idx, :3]  # (B, T', N, 3): spheres' centres are their origins
        p_V = transform_points(invert_pose(ctx.pose(self.vessel, frames)), centres)
        inside = ctx.cavity(self.vessel).contains(p_V, self.above_rim_m)
        fraction = inside.mean(axis=-1)
        n = len(idx)

        def describe(b: int, j: int) -> str:
            k = int(inside[b, j].sum())
            return f"{k} of {n} ({100 * fraction[b, j]:.0f}%) inside '{self.vessel}', need >= {100 * self.min_fraction:.0f}%"

        return _Frames(fraction >= self.min_fraction - 1e-12, self.min_fraction - fraction, describe)


class HingeAnglePredicate(_Timed):
    """The hinged ``object``'s angle about its hinge axis relative to its parent, from their
    poses (the rotation of ``X_PO`` away from its angle-0 value, projected on the axis), lies
    in ``[min_rad, max_rad]``."""

    type: Literal["hinge_angle"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="An object with a hinge (attached) in the scene.")
    min_rad: float | None = Field(default=None, description="Lowest accepted angle (rad); null = no lower bound.")
    max_rad: float | None = Field(default=None, description="Highest accepted angle (rad); null = no upper bound.")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object",)

    @model_validator(mode="after")
    def _range(self) -> HingeAnglePredicate:
        if self.min_rad is None and self.max_rad is None:
            raise FieldError(("min_rad",), "give min_rad, max_rad or both")
        if self.min_rad is not None and self.max_rad is not None and not self.min_rad < self.max_rad:
            raise FieldError(("max_rad",), f"must exceed min_rad ({self.min_rad})")
        return self

    def object_refs(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        yield from super().object_refs(task)
        try:
            hinge = task.scene.object(self.object).attached
        except KeyError:
            return
        if hinge is not None:
            yield ("object",), hinge.parent

    def problems(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        try:
            obj = task.scene.object(self.object)
        except KeyError:
            return
        if obj.attached is None:
            hinged = [o.name for o in task.scene.objects if o.attached is not None]
            yield ("object",), f"'{self.object}' has no hinge (hinged objects: {hinged})"

    def angles(self, ctx: _Context, frames: NDArray[np.int64]) -> F:
        """The hinge angle ``(B, T')`` (rad, in (-pi, pi])."""
        obj = ctx.scene.object(self.object)
        hinge = obj.attached
        assert hinge is not None
        parent = ctx.scene.object(hinge.parent)
        q_PO0 = quat_multiply(quat_conjugate(np.asarray(parent.pose[3:], float)), np.asarray(obj.pose[3:], float))
        q_WP, q_WO = ctx.pose(hinge.parent, frames)[..., 3:], ctx.pose(self.object, frames)[..., 3:]
        q_PO = quat_multiply(quat_conjugate(normalize_quat(q_WP)), normalize_quat(q_WO))
        q_turn = quat_multiply(q_PO, quat_conjugate(np.broadcast_to(q_PO0, q_PO.shape)))
        along = q_turn[..., 1:] @ hinge.axis_unit()
        angle = 2.0 * np.arctan2(along, q_turn[..., 0])
        return (angle + math.pi) % (2.0 * math.pi) - math.pi

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        angle = self.angles(ctx, frames)
        low = -math.inf if self.min_rad is None else self.min_rad
        high = math.inf if self.max_rad is None else self.max_rad
        badness = np.maximum(low - angle, angle - high)
        need = (f"needs [{low:.2f}, {high:.2f}] rad" if self.min_rad is not None and self.max_rad is not None
                else f"needs >= {low:.2f} rad" if self.min_rad is not None else f"needs <= {high:.2f} rad")

        def describe(b: int, j: int) -> str:
            a = angle[b, j]
            return f"at {a:.2f} rad ({math.degrees(a):.1f}°), {need}"

        return _Frames(badness <= 1e-9, badness, describe)


class NothingOffTablePredicate(_Timed):
    """No object's centre is more than ``tolerance_m`` below the table top or beyond the
    table's edge."""

    type: Literal["nothing_off_table"] = Field(description="Predicate tag.")
    objects: tuple[str, ...] | None = Field(
        default=None, description="Objects to watch; null = every object that is not fixed (particles only with include_particles)."
    )
    include_particles: bool = Field(default=False, description="With objects null: watch particle spheres too.")
    tolerance_m: float = Field(default=0.01, ge=0, description="Slack below the top and beyond the edge (m).")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("objects",)

    def label(self) -> str:
        return "nothing_off_table" if self.objects is None else super().label()

    def watched(self, task: TaskSpec) -> tuple[str, ...]:
        if self.objects is not None:
            return self.objects
        particles = task.scene.all_particle_names()
        return tuple(o.name for o in task.scene.objects
                     if not o.fixed and (self.include_particles or o.name not in particles))

    def object_refs(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        if self.objects is not None:
            yield from super().object_refs(task)
        else:
            for name in self.watched(task):
                yield ("objects",), name

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        names = self.watched(ctx.task)
        table = ctx.scene.table
        if not names:
            shape = (ctx.batch, len(frames))
            return _Frames(np.ones(shape, bool), np.zeros(shape), lambda b, j: "")
        centres = np.stack([ctx.centre(n, frames) for n in names], axis=2)  # (B, T', N, 3)
        below = table.height - centres[..., 2] - self.tolerance_m
        beyond = np.maximum(np.abs(centres[..., 0] - table.center[0]) - 0.5 * table.size[0],
                            np.abs(centres[..., 1] - table.center[1]) - 0.5 * table.size[1]) - self.tolerance_m
        excess = np.maximum(below, beyond)

        def describe(b: int, j: int) -> str:
            out = []
            for k in np.flatnonzero(excess[b, j] > 1e-9):
                if below[b, j, k] >= beyond[b, j, k]:
                    out.append(f"'{names[k]}' centre {_cm(below[b, j, k] + self.tolerance_m)} below the table top")
                else:
                    out.append(f"'{names[k]}' centre {_cm(beyond[b, j, k] + self.tolerance_m)} beyond the table edge")
            return "; ".join(out)

        badness = excess.max(axis=-1)
        return _Frames(badness <= 1e-9, badness, describe)


class HungPredicate(_Timed):
    """``object``, a mug (a bucket with a ``handle``), hangs by its handle from ``peg`` (a
    fixed capsule or cylinder): the peg's axis passes through the handle's opening, the mug's
    lowest point is at least ``table_clearance_m`` above the table, its centre moved less than
    ``max_motion_m`` over the last ``settle_s`` (it rests, it is not falling or swinging), and,
    when the rollout's TCP poses are known (a simulator's rollout; not a video's tracks), the
    TCP is at least ``robot_clearance_m`` from the mug's bounding box."""

    type: Literal["hung"] = Field(description="Predicate tag.")
    object: str = Field(min_length=1, description="The mug: a bucket with a handle.")
    peg: str = Field(min_length=1, description="The peg: a fixed capsule or cylinder.")
    table_clearance_m: float = Field(default=0.005, ge=0, description="Least height of the mug's lowest point above the table (m).")
    settle_s: float = Field(default=0.25, gt=0, description="Window over which the mug must be still (s).")
    max_motion_m: float = Field(default=0.01, gt=0, description="Largest motion of the mug's centre over that window (m).")
    robot_clearance_m: float = Field(default=0.03, ge=0, description="Least distance of the TCP from the mug's bounding box (m).")
    at: At = Field(default="final", description=AT_DESCRIPTION)

    _object_fields: ClassVar[tuple[str, ...]] = ("object", "peg")

    def needed_objects(self, task: TaskSpec) -> list[str]:
        fixed = {o.name for o in task.scene.objects if o.fixed}
        return [name for name in super().needed_objects(task) if name not in fixed]

    def problems(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        from caster_core.scene import BucketShape, CapsuleShape, CylinderShape

        mug, peg = task.scene.object(self.object), task.scene.object(self.peg)
        if not (isinstance(mug.shape, BucketShape) and mug.shape.handle is not None):
            yield ("object",), f"'{self.object}' is not a bucket with a handle"
        if not (isinstance(peg.shape, CapsuleShape | CylinderShape) and peg.fixed):
            yield ("peg",), f"'{self.peg}' is not a fixed capsule or cylinder"

    def _peg_axis_W(self, ctx: _Context) -> tuple[F, float]:
        """Points ``(K, 3)`` along the peg's axis in ``W`` (2 mm apart) and the peg's radius."""
        from caster_core.scene import initial_poses

        peg = ctx.scene.object(self.peg)
        length = peg.shape.length + 2 * peg.shape.radius if peg.shape.type == "capsule" else peg.shape.height
        z = np.linspace(-0.5 * length, 0.5 * length, max(2, int(math.ceil(length / 0.002)) + 1))
        axis_O = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
        X_WP = initial_poses(ctx.scene)[self.peg]
        return axis_O @ X_WP[:3, :3].T + X_WP[:3, 3], float(peg.shape.radius)

    def frames(self, ctx: _Context, frames: NDArray[np.int64]) -> _Frames:
        shape = ctx.scene.object(self.object).shape
        handle = shape.handle
        axis_W, peg_radius = self._peg_axis_W(ctx)
        X_WO = ctx.pose(self.object, frames)  # (B, T', 7)
        axis_O = transform_points(invert_pose(X_WO), np.broadcast_to(axis_W, (*X_WO.shape[:-1], *axis_W.shape)))
        x, y, zz = axis_O[..., 0], axis_O[..., 1], axis_O[..., 2]
        cz, t = handle.center_z, handle.thickness
        inner_x = shape.radius_at(cz) + handle.reach - t
        half_open = 0.5 * handle.height - t
        # How far each axis point is from the opening (<= 0: inside), then the best point.
        outside = np.maximum.reduce([shape.radius_at(cz) - x, x - inner_x, np.abs(zz - cz) - half_open,
                                     np.abs(y) - (0.5 * handle.width + peg_radius)])
        through = outside.min(axis=-1)
        low, high = ctx.aabb(self.object, frames)
        height = low[..., 2] - ctx.scene.table.height
        window = max(1, int(round(self.settle_s * ctx.task.clock.fps)))
        earlier = np.maximum(frames - window, 0)
        motion = np.linalg.norm(ctx.centre(self.object, frames) - ctx.centre(self.object, earlier), axis=-1)
        parts = [
            (through, lambda v: f"the peg '{self.peg}' misses the handle's opening by {_cm(v)}"),
            (self.table_clearance_m - height, lambda v: f"lowest point {_cm(self.table_clearance_m - v)} above the table (needs {_cm(self.table_clearance_m)})"),
            (motion - self.max_motion_m, lambda v: f"moved {_cm(v + self.max_motion_m)} in the last {self.settle_s:g} s (not at rest)"),
        ]
        if ctx.tcp is not None:
            tcp = ctx.tcp[:, frames, :3]
            gap = np.linalg.norm(np.maximum(np.maximum(low - tcp, tcp - high), 0.0), axis=-1)
            parts.append((self.robot_clearance_m - gap, lambda v: f"the TCP is {_cm(self.robot_clearance_m - v)} from the mug (needs {_cm(self.robot_clearance_m)})"))
        badness, describe = _worst(parts)
        return _Frames(badness <= 1e-9, badness, describe)


# --- whole-rollout predicates -----------------------------------------------------------------------


class TraceMatchesPredicate(_Predicate):
    """The ``tip`` of ``tool`` draws ``stroke`` on ``surface``.

    The drawing plane is the top face of the surface's bounding box in its own frame ``S``
    (z = its top, x and y within its footprint); the tip draws at the frames where it is
    within ``contact_distance_m`` of that plane (above or below) inside the footprint. The
    drawn points (their x, y in ``S``) must lie on the target polyline within
    ``mean_tolerance_m`` on average and ``max_tolerance_m`` at worst, and cover it: at least
    ``min_coverage`` of the polyline's length (sampled every millimetre) must be within
    ``coverage_tolerance_m`` of a drawn point. Judged over the whole rollout."""

    type: Literal["trace_matches"] = Field(description="Predicate tag.")
    tool: str = Field(min_length=1, description="The object that draws (a pen, a marker, a sponge).")
    tip: Vec3 = Field(default=(0.0, 0.0, 0.0), description="The drawing point in the tool's frame (m).")
    surface: str = Field(min_length=1, description="The object drawn on; its top face is the drawing plane.")
    stroke: tuple[tuple[float, float], ...] = Field(
        min_length=2, description="Target polyline: x, y points (m) in the surface's frame, in drawing order."
    )
    contact_distance_m: float = Field(default=0.01, gt=0, description="Largest tip distance from the plane that counts as drawing (m).")
    mean_tolerance_m: float = Field(default=0.01, gt=0, description="Largest mean distance of the drawn points from the stroke (m).")
    max_tolerance_m: float = Field(default=0.03, gt=0, description="Largest distance of any drawn point from the stroke (m).")
    coverage_tolerance_m: float = Field(default=0.01, gt=0, description="How close a drawn point must come to cover a stroke point (m).")
    min_coverage: float = Field(default=0.8, ge=0, le=1, description="Smallest covered share of the stroke's length (0..1).")

    _object_fields: ClassVar[tuple[str, ...]] = ("tool", "surface")

    def metrics(self, ctx: _Context) -> dict[str, F]:
        """Per row ``(B,)``: ``drawn`` frames, ``mean`` and ``max`` distance (m; NaN with
        nothing drawn) and ``coverage`` (0..1)."""
        frames = np.arange(ctx.steps)
        X_WT = ctx.pose(self.tool, frames)
        X_WS = ctx.pose(self.surface, frames)
        tip_W = transform_points(X_WT, np.asarray(self.tip, float)[None])[..., 0, :]
        tip_S = transform_points(invert_pose(X_WS), tip_W[..., None, :])[..., 0, :]  # (B, T, 3)
        from caster_core.shapes import part_aabb

        boxes = [part_aabb(p) for p in ctx.parts(self.surface)]
        low, high = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
        drawing = (np.abs(tip_S[..., 2] - high[2]) <= self.contact_distance_m) & np.all(
            (tip_S[..., :2] >= low[:2]) & (tip_S[..., :2] <= high[:2]), axis=-1)
        poly = np.asarray(self.stroke, float)
        dist = _distance_to_polyline(tip_S[..., :2], poly)  # (B, T)
        samples = _sample_polyline(poly, 0.001)  # (S, 2)
        gaps = np.linalg.norm(tip_S[:, :, None, :2] - samples[None, None], axis=-1)  # (B, T, S)
        gaps = np.where(drawing[..., None], gaps, np.inf)
        covered = gaps.min(axis=1) <= self.coverage_tolerance_m  # (B, S)
        count = drawing.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(count > 0, np.where(drawing, dist, 0.0).sum(axis=1) / np.maximum(count, 1), np.nan)
        worst = np.where(count > 0, np.where(drawing, dist, -np.inf).max(axis=1), np.nan)
        return {"drawn": count, "mean": mean, "max": worst, "coverage": covered.mean(axis=1)}

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        m = self.metrics(ctx)
        drew = m["drawn"] > 0
        ok = drew & (np.nan_to_num(m["mean"], nan=np.inf) <= self.mean_tolerance_m) & (
            np.nan_to_num(m["max"], nan=np.inf) <= self.max_tolerance_m) & (m["coverage"] >= self.min_coverage - 1e-12)
        reasons: Reasons = [[] for _ in range(ctx.batch)]
        for b in np.flatnonzero(~ok):
            if not drew[b]:
                detail = f"the tip never came within {_cm(self.contact_distance_m)} of '{self.surface}'"
            else:
                bits = []
                if m["mean"][b] > self.mean_tolerance_m:
                    bits.append(f"mean distance {_cm(m['mean'][b])} (limit {_cm(self.mean_tolerance_m)})")
                if m["max"][b] > self.max_tolerance_m:
                    bits.append(f"max distance {_cm(m['max'][b])} (limit {_cm(self.max_tolerance_m)})")
                if m["coverage"][b] < self.min_coverage - 1e-12:
                    bits.append(f"covers {100 * m['coverage'][b]:.0f}% of the stroke (need {100 * self.min_coverage:.0f}%)")
                detail = ", ".join(bits)
            reasons[b].append(f"{self.label()}: {detail}")
        return ok, reasons


def _distance_to_polyline(points: F, poly: F) -> F:
    """Distance ``(...)`` of 2-D points ``(..., 2)`` to the polyline ``(K, 2)``."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    rel = points[..., None, :] - a  # (..., K-1, 2)
    s = np.clip(np.sum(rel * ab, axis=-1) / length2, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(points[..., None, :] - closest, axis=-1).min(axis=-1)


def _sample_polyline(poly: F, spacing: float) -> F:
    """Points ``(S, 2)`` along the polyline ``(K, 2)`` at about ``spacing`` (m), ends included."""
    out = [poly[:1]]
    for a, b in zip(poly[:-1], poly[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


class MaxForcePredicate(_Predicate):
    """The peak contact force over the rollout on each of ``objects`` stays at or below
    ``limit_n``. Needs the rollout's ``peak_contact_force_n`` (the force between each object
    and the robot or what it holds)."""

    type: Literal["max_force"] = Field(description="Predicate tag.")
    objects: tuple[str, ...] | None = Field(default=None, description="Objects to watch; null = the task's irrelevant objects.")
    limit_n: float | None = Field(default=None, gt=0, description="Largest allowed peak force (N); null = the task's constraints.max_force_n.")

    _object_fields: ClassVar[tuple[str, ...]] = ("objects",)

    def watched(self, task: TaskSpec) -> tuple[str, ...]:
        return task.irrelevant if self.objects is None else self.objects

    def label(self) -> str:
        return "max_force" if self.objects is None else super().label()

    def object_refs(self, task: TaskSpec) -> Iterator[tuple[tuple[str | int, ...], str]]:
        for i, name in enumerate(self.watched(task)):
            yield ("objects", i), name

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        names = self.watched(ctx.task)
        limit = self.limit_n if self.limit_n is not None else ctx.task.constraints.max_force_n
        reasons: Reasons = [[] for _ in range(ctx.batch)]
        if not names:
            return np.ones(ctx.batch, bool), reasons
        if ctx.forces is None:
            raise BadInputError(f"{self.label()} needs the peak contact forces (B, M): pass peak_contact_force_n")
        force = ctx.forces[:, [ctx.index[n] for n in names]]  # (B, N)
        ok = np.all(force <= limit, axis=1)
        for b in np.flatnonzero(~ok):
            bad = ", ".join(f"{force[b, k]:.1f} N on '{names[k]}'" for k in np.flatnonzero(force[b] > limit))
            reasons[b].append(f"{self.label()}: peak contact force {bad} (limit {limit:g} N)")
        return ok, reasons


# --- composition ------------------------------------------------------------------------------------


class AllPredicate(_Predicate):
    """Every one of ``of`` holds."""

    type: Literal["all"] = Field(description="Predicate tag.")
    of: tuple[Predicate, ...] = Field(min_length=1, description="The predicates that must all hold.")

    def label(self) -> str:
        return "all(" + ", ".join(p.label() for p in self.of) + ")"

    def children(self) -> Iterator[tuple[tuple[str | int, ...], _Predicate]]:
        for i, p in enumerate(self.of):
            yield ("of", i), p

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        ok = np.ones(ctx.batch, bool)
        reasons: Reasons = [[] for _ in range(ctx.batch)]
        for child in self.of:
            child_ok, child_reasons = child.judge(ctx)
            ok &= child_ok
            for b in range(ctx.batch):
                reasons[b] += child_reasons[b]
        return ok, reasons


class AnyPredicate(_Predicate):
    """At least one of ``of`` holds."""

    type: Literal["any"] = Field(description="Predicate tag.")
    of: tuple[Predicate, ...] = Field(min_length=1, description="The predicates of which one must hold.")

    def label(self) -> str:
        return "any(" + ", ".join(p.label() for p in self.of) + ")"

    def children(self) -> Iterator[tuple[tuple[str | int, ...], _Predicate]]:
        for i, p in enumerate(self.of):
            yield ("of", i), p

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        ok = np.zeros(ctx.batch, bool)
        collected: Reasons = [[] for _ in range(ctx.batch)]
        for child in self.of:
            child_ok, child_reasons = child.judge(ctx)
            ok |= child_ok
            for b in range(ctx.batch):
                collected[b] += child_reasons[b]
        reasons: Reasons = [[] for _ in range(ctx.batch)]
        for b in np.flatnonzero(~ok):
            reasons[b] = [f"any: none of {len(self.of)} held", *collected[b]]
        return ok, reasons


class NotPredicate(_Predicate):
    """``of`` does not hold."""

    type: Literal["not"] = Field(description="Predicate tag.")
    of: Predicate = Field(description="The predicate that must fail.")

    def label(self) -> str:
        return f"not({self.of.label()})"

    def children(self) -> Iterator[tuple[tuple[str | int, ...], _Predicate]]:
        yield ("of",), self.of

    def judge(self, ctx: _Context) -> tuple[B_, Reasons]:
        child_ok, _ = self.of.judge(ctx)
        reasons: Reasons = [[f"{self.label()}: it held"] if held else [] for held in child_ok]
        return ~child_ok, reasons


Predicate = Annotated[
    AllPredicate | AnyPredicate | NotPredicate | InsidePredicate | OnTopPredicate | StackedPredicate
    | UprightPredicate | NearPosePredicate | PouredFractionPredicate | HingeAnglePredicate
    | TraceMatchesPredicate | MaxForcePredicate | NothingOffTablePredicate | HungPredicate,
    Field(discriminator="type"),
]

for _model in (AllPredicate, AnyPredicate, NotPredicate):
    _model.model_rebuild()

#: Every predicate tag.
PREDICATE_TYPES = ("all", "any", "not", "inside", "on_top", "stacked", "upright", "near_pose", "poured_fraction",
                   "hinge_angle", "trace_matches", "max_force", "nothing_off_table", "hung")


# --- checking against a task --------------------------------------------------------------------------


def predicate_problems(predicate: _Predicate, task: TaskSpec) -> list[tuple[tuple[str | int, ...], str]]:
    """``(location, reason)`` of every way ``predicate`` does not fit ``task``'s scene: an
    unknown object (with the closest name suggested), a missing particle group, a container
    without a cavity, an object without a hinge. Locations are relative to the predicate."""
    known = list(task.scene.object_names())
    out: list[tuple[tuple[str | int, ...], str]] = []
    for loc, name in _own_names(predicate):
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else f" (objects: {sorted(known)})"
            out.append((loc, f"no object named '{name}' in the scene{hint}"))
    if not out:
        out += list(predicate.problems(task))
    for loc, child in predicate.children():
        out += [(loc + sub, reason) for sub, reason in predicate_problems(child, task)]
    return out


def _own_names(predicate: _Predicate) -> Iterator[tuple[tuple[str | int, ...], str]]:
    """The object names written in the predicate's own fields (not the ones implied by defaults)."""
    for f in predicate._object_fields:
        value = getattr(predicate, f)
        if isinstance(value, str):
            yield (f,), value
        elif value:
            for i, name in enumerate(value):
                yield (f, i), name


# --- evaluation ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SuccessReport:
    """The verdict on a batch: ``passed`` ``(B,)`` bool and ``reasons``, per row the failing
    sub-predicates with their numbers (empty for a row that passed)."""

    passed: NDArray[np.bool_]
    reasons: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        passed = np.array(self.passed, dtype=bool, copy=True).reshape(-1)
        passed.setflags(write=False)
        if len(self.reasons) != len(passed):
            raise ValueError(f"reasons must have one entry per row ({len(passed)}), got {len(self.reasons)}")
        object.__setattr__(self, "passed", passed)
        object.__setattr__(self, "reasons", tuple(tuple(r) for r in self.reasons))

    @property
    def success_rate(self) -> float:
        """Share of rows that passed (0..1)."""
        return float(self.passed.mean()) if len(self.passed) else 0.0

    def explain(self, row: int) -> str:
        """One line for row ``row``: ``passed`` or the reasons joined by ``; ``."""
        return "passed" if self.passed[row] else "; ".join(self.reasons[row])


def evaluate(
    predicate: _Predicate,
    task: TaskSpec,
    object_names: Sequence[str],
    object_poses: F,
    peak_contact_force_n: F | None = None,
    tcp_poses: F | None = None,
) -> SuccessReport:
    """Judge ``predicate`` on ``object_poses`` ``(B, T, M, 7)`` (``X_WO`` of ``object_names``
    on the video clock), for ``max_force`` ``peak_contact_force_n`` ``(B, M)`` (N), and, where
    given, the robot's TCP poses ``tcp_poses`` ``(B, T, 7)`` (``hung`` reads them).

    Every object the predicate reads must be among ``object_names``; otherwise, or for bad
    shapes, a :class:`BadInputError`.
    """
    names = tuple(object_names)
    poses = np.asarray(object_poses, dtype=np.float64)
    if poses.ndim != 4 or poses.shape[2:] != (len(names), 7) or poses.shape[0] < 1 or poses.shape[1] < 1:
        raise BadInputError(f"object_poses must be (B, T, {len(names)}, 7) with B, T >= 1, got shape {poses.shape}")
    forces = None
    if peak_contact_force_n is not None:
        forces = np.asarray(peak_contact_force_n, dtype=np.float64)
        if forces.shape != (poses.shape[0], len(names)):
            raise BadInputError(f"peak_contact_force_n must be {(poses.shape[0], len(names))} (B, M), got shape {forces.shape}")
    missing = sorted(set(predicate.needed_objects(task)) - set(names))
    if missing:
        raise BadInputError(f"{predicate.label()}: the poses do not include {missing}",
                            "pass the poses of every object the predicate names")
    tcp = None
    if tcp_poses is not None:
        tcp = np.asarray(tcp_poses, dtype=np.float64)
        if tcp.shape != (*poses.shape[:2], 7):
            raise BadInputError(f"tcp_poses must be {(*poses.shape[:2], 7)} (B, T, 7), got shape {tcp.shape}")
    passed, reasons = predicate.judge(_Context(task, names, poses, forces, tcp))
    return SuccessReport(passed, tuple(tuple(r) for r in reasons))


def evaluate_rollout(predicate: _Predicate, task: TaskSpec, rollout: RolloutBatch) -> SuccessReport:
    """:func:`evaluate` on a simulator's :class:`~caster_core.types.RolloutBatch`; rows
    flagged ``unstable`` fail with the reason ``physics diverged``."""
    report = evaluate(predicate, task, rollout.object_names, rollout.object_poses, rollout.peak_contact_force_n, rollout.ee_poses)
    unstable = np.asarray(rollout.unstable, bool)
    if not unstable.any():
        return report
    reasons = tuple(("physics diverged",) if u else r for u, r in zip(unstable, report.reasons))
    return SuccessReport(report.passed & ~unstable, reasons)
