"""The evaluation protocol (DESIGN.md section 7): which candidates are executed, the world they
are executed in, and the statistics that are reported.

- **Selection** (:func:`select_for_execution`): of an optimization run's final population,
  only feasible candidates count; the lowest-cost ``quantile`` of them (at least one) is the
  *pool*; ``count`` candidates are drawn from it uniformly without replacement. A pool smaller
  than ``count`` is used whole and the rest is drawn with replacement from it, so a run
  always executes ``count`` trajectories. No feasible candidate: an empty selection, and the
  run counts as a failure.
- **Evaluation world** (:func:`perturb_scene`): the optimization twin's scene with every free
  object moved by planar position noise and yaw noise, and masses and frictions scaled by
  random factors (:class:`EvaluationWorldSettings` holds the levels; the defaults are the
  fixed benchmark settings). Heights are unchanged, fixtures untouched, hinged parts move
  rigidly with the object they hang on, particles stay in their container.
- **Statistics** (:func:`summarize`, :func:`summarize_tasks`): a run's score is the fraction
  of its executions that succeeded (0 when it produced no trajectory); a task reports the mean
  and standard error of its runs' scores; several tasks report the pooled mean and standard
  error over all runs and the mean of the per-task means.

Poses are ``[x, y, z, qw, qx, qy, qz]`` in the world frame ``W`` (z up), SI units.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, quat_from_rotvec, quat_to_matrix
from caster_core.ranking import feasible_mask
from caster_core.scene import ObjectSpec, SceneSpec
from caster_core.specbase import StrictModel
from caster_core.types import OptResult

__all__ = [
    "execution_pool",
    "select_for_execution",
    "EvaluationWorldSettings",
    "DEFAULT_EVALUATION_WORLD",
    "ObjectPerturbation",
    "WorldPerturbation",
    "draw_perturbation",
    "apply_perturbation",
    "perturb_scene",
    "RunOutcome",
    "Summary",
    "TaskAggregate",
    "standard_error",
    "run_score",
    "summarize",
    "summarize_tasks",
]

Seed = int | np.random.Generator


def _rng(seed: Seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise BadInputError(f"seed must be a non-negative integer or a numpy Generator, got {seed!r}",
                            "pass seed=0 (or any int >= 0)")
    return np.random.default_rng(int(seed))


# --- selection -----------------------------------------------------------------------------


def execution_pool(result: OptResult, quantile: float = 0.25) -> NDArray[np.intp]:
    """Indices into ``result.population`` of the candidates eligible for execution, lowest
    cost first (ties in population order).

    Feasible candidates only (finite cost, zero violation, :func:`caster_core.ranking.feasible_mask`);
    of ``n`` feasible ones, the ``m = max(1, ceil(quantile * n))`` cheapest, plus any further
    candidate whose cost equals the ``m``-th (so the pool is a cost threshold and does not
    depend on the population's order). Empty when nothing is feasible.
    """
    if not (0.0 < quantile <= 1.0):
        raise BadInputError(f"quantile must be in (0, 1], got {quantile}", "the paper's rule uses 0.25 (the lowest-cost quartile)")
    costs = np.asarray(result.costs, dtype=np.float64)
    feasible = np.flatnonzero(feasible_mask(costs, result.violations))
    if feasible.size == 0:
        return np.zeros(0, dtype=np.intp)
    ordered = feasible[np.argsort(costs[feasible], kind="stable")]
    m = max(1, math.ceil(quantile * ordered.size - 1e-9))
    threshold = costs[ordered[m - 1]]
    return ordered[costs[ordered] <= threshold].astype(np.intp)


def select_for_execution(result: OptResult, count: int = 3, quantile: float = 0.25, *, seed: Seed) -> NDArray[np.intp]:
    """Indices ``(count,)`` into ``result.population`` of the candidates to execute, in draw
    order; ``(0,)`` when no candidate is feasible (the run then counts as a failure).

    ``count`` candidates are drawn uniformly without replacement from
    :func:`execution_pool`. When the pool holds fewer than ``count``, every pool member is
    taken once (in random order) and the remaining draws are uniform with replacement from
    the pool, so a run always executes ``count`` trajectories (each execution gets its own
    evaluation world, so a repeated candidate is still a new trial). Same result and seed:
    same indices.
    """
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise BadInputError(f"count must be an integer >= 1, got {count!r}", "the paper executes 3 candidates per run")
    pool = execution_pool(result, quantile)
    rng = _rng(seed)
    if pool.size == 0:
        return np.zeros(0, dtype=np.intp)
    if pool.size >= count:
        return rng.choice(pool, size=int(count), replace=False).astype(np.intp)
    extra = rng.choice(pool, size=int(count) - pool.size, replace=True)
    return np.concatenate([rng.permutation(pool), extra]).astype(np.intp)


# --- the evaluation world ------------------------------------------------------------------


class EvaluationWorldSettings(StrictModel):
    """How the evaluation world differs from the optimization twin. The defaults are the fixed
    settings of the benchmark; change them only for a study of robustness and say so."""

    position_std_m: float = Field(
        default=0.005, ge=0,
        description="Standard deviation of the planar position noise of each free object, per axis x and y of W (m).",
    )
    yaw_std_rad: float = Field(
        default=math.radians(2.0), ge=0,
        description="Standard deviation of each free object's rotation about W's z axis through its origin (rad; default 2 deg).",
    )
    clip_sigmas: float = Field(
        default=3.0, gt=0,
        description="Position and yaw noise are clipped at this many standard deviations (so at most 15 mm and 6 deg by default).",
    )
    mass_scale_range: tuple[float, float] = Field(
        default=(0.8, 1.2),
        description="Each movable object's mass is multiplied by a factor drawn uniformly from [low, high] (dimensionless).",
    )
    friction_scale_range: tuple[float, float] = Field(
        default=(0.8, 1.2),
        description="Each movable object's sliding friction is multiplied by a factor drawn uniformly from [low, high].",
    )
    table_friction_scale_range: tuple[float, float] = Field(
        default=(0.8, 1.2),
        description="The table top's sliding friction is multiplied by a factor drawn uniformly from [low, high].",
    )

    @model_validator(mode="after")
    def _ranges(self) -> EvaluationWorldSettings:
        for name in ("mass_scale_range", "friction_scale_range", "table_friction_scale_range"):
            low, high = getattr(self, name)
            if not (0.0 < low <= high and math.isfinite(high)):
                raise ValueError(f"{name} must satisfy 0 < low <= high, got {[low, high]}")
        return self


DEFAULT_EVALUATION_WORLD = EvaluationWorldSettings()
"""The fixed evaluation settings: 5 mm and 2 deg pose noise (clipped at 3 sigma), masses and
frictions scaled by factors in [0.8, 1.2]."""


@dataclass(frozen=True)
class ObjectPerturbation:
    """What changes for one object: its origin moves by ``dx_m, dy_m`` (m, along W's x and y)
    and the object turns by ``dyaw_rad`` about W's z axis through its origin; its mass and
    friction are multiplied by ``mass_scale`` and ``friction_scale``. A hinged object's own
    pose delta is 0 (it moves with its parent); for a particle group the factors apply to
    every sphere and the pose delta is 0 (spheres start where their container is)."""

    dx_m: float
    dy_m: float
    dyaw_rad: float
    mass_scale: float
    friction_scale: float

    def to_dict(self) -> dict[str, float]:
        return {"dx_m": self.dx_m, "dy_m": self.dy_m, "dyaw_rad": self.dyaw_rad,
                "mass_scale": self.mass_scale, "friction_scale": self.friction_scale}


@dataclass(frozen=True)
class WorldPerturbation:
    """One draw of the evaluation world: ``objects`` by object name (every object that is not
    a fixture and not a particle sphere), ``particle_groups`` by group name, and the table's
    friction factor. Fixtures are absent: they never change."""

    objects: Mapping[str, ObjectPerturbation]
    particle_groups: Mapping[str, ObjectPerturbation]
    table_friction_scale: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", MappingProxyType(dict(self.objects)))
        object.__setattr__(self, "particle_groups", MappingProxyType(dict(self.particle_groups)))
        object.__setattr__(self, "table_friction_scale", float(self.table_friction_scale))

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible, for a run's provenance."""
        return {
            "objects": {name: p.to_dict() for name, p in self.objects.items()},
            "particle_groups": {name: p.to_dict() for name, p in self.particle_groups.items()},
            "table_friction_scale": self.table_friction_scale,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> WorldPerturbation:
        """The perturbation :meth:`to_dict` wrote (a run record's ``world``)."""
        return cls(objects={n: ObjectPerturbation(**p) for n, p in data["objects"].items()},
                   particle_groups={n: ObjectPerturbation(**p) for n, p in data["particle_groups"].items()},
                   table_friction_scale=data["table_friction_scale"])


def _hinge_root(scene: SceneSpec, obj: ObjectSpec) -> ObjectSpec:
    """The object at the top of ``obj``'s hinge chain (``obj`` itself when it is not hinged)."""
    while obj.attached is not None:
        obj = scene.object(obj.attached.parent)
    return obj


def draw_perturbation(scene: SceneSpec, seed: Seed, settings: EvaluationWorldSettings = DEFAULT_EVALUATION_WORLD) -> WorldPerturbation:
    """Draw the evaluation world's changes for ``scene``.

    The draws go object by object in scene order (particle spheres and fixtures skipped),
    five numbers each (x, y and yaw noise from a normal distribution clipped at
    ``clip_sigmas``, then the mass and friction factors, uniform), then the table's friction
    factor, then two factors per particle group. Same scene, seed and settings: same draw.
    """
    rng = _rng(seed)
    clip = settings.clip_sigmas
    particles = scene.all_particle_names()
    objects: dict[str, ObjectPerturbation] = {}
    for obj in scene.objects:
        if obj.fixed or obj.name in particles:
            continue
        dx, dy, dyaw = np.clip(rng.standard_normal(3), -clip, clip)
        mass = rng.uniform(*settings.mass_scale_range)
        friction = rng.uniform(*settings.friction_scale_range)
        free = obj.attached is None
        objects[obj.name] = ObjectPerturbation(
            dx_m=float(dx * settings.position_std_m) if free else 0.0,
            dy_m=float(dy * settings.position_std_m) if free else 0.0,
            dyaw_rad=float(dyaw * settings.yaw_std_rad) if free else 0.0,
            mass_scale=float(mass), friction_scale=float(friction),
        )
    table = float(rng.uniform(*settings.table_friction_scale_range))
    groups = {
        g.name: ObjectPerturbation(0.0, 0.0, 0.0, float(rng.uniform(*settings.mass_scale_range)),
                                   float(rng.uniform(*settings.friction_scale_range)))
        for g in scene.particles
    }
    return WorldPerturbation(objects=objects, particle_groups=groups, table_friction_scale=table)


def _planar_delta(pose: Sequence[float], p: ObjectPerturbation) -> NDArray[np.float64]:
    """``D`` ``(7,)``: the rigid motion of W that turns by ``p.dyaw_rad`` about the vertical
    through the position of ``pose`` and then shifts by ``(p.dx_m, p.dy_m, 0)``."""
    q = quat_from_rotvec(np.array([0.0, 0.0, p.dyaw_rad]))
    centre = np.asarray(pose[:3], dtype=np.float64)
    shift = centre + np.array([p.dx_m, p.dy_m, 0.0]) - quat_to_matrix(q) @ centre
    shift[2] = 0.0  # a turn about a vertical axis keeps every height
    return np.concatenate([shift, q])


def apply_perturbation(scene: SceneSpec, perturbation: WorldPerturbation) -> SceneSpec:
    """``scene`` with ``perturbation`` applied.

    A free object's pose becomes ``D X_WO`` (:class:`ObjectPerturbation`); a hinged object
    gets the ``D`` of the free object at the top of its hinge chain, so hinges stay where
    they were on their parents (none, if that object is a fixture). Heights and the tilt of
    every object are unchanged. Masses and frictions are scaled; fixtures, the robot, the
    cameras and the table's geometry are untouched. Particle groups are regenerated by the
    scene format, so spheres inside a container start inside the moved container.
    """
    particles = scene.all_particle_names()
    unknown = sorted(set(perturbation.objects) - set(scene.object_names()))
    if unknown:
        raise BadInputError(f"the perturbation names objects {unknown} that the scene does not have",
                            "draw the perturbation for this scene with draw_perturbation")
    deltas: dict[str, NDArray[np.float64]] = {}
    for obj in scene.objects:
        if obj.attached is None and obj.name in perturbation.objects:
            deltas[obj.name] = _planar_delta(obj.pose, perturbation.objects[obj.name])
    objects = []
    for obj in scene.objects:
        if obj.name in particles:
            continue
        p = perturbation.objects.get(obj.name)
        if obj.fixed or p is None:
            objects.append(obj)
            continue
        update: dict[str, Any] = {"mass_kg": obj.mass_kg * p.mass_scale, "friction": obj.friction * p.friction_scale}
        delta = deltas.get(_hinge_root(scene, obj).name)
        if delta is not None:
            pose = compose_poses(delta, np.asarray(obj.pose, dtype=np.float64))
            pose[2] = obj.pose[2]
            update["pose"] = tuple(float(c) for c in pose)
        objects.append(obj.model_copy(update=update))
    groups = []
    for group in scene.particles:
        g = perturbation.particle_groups.get(group.name)
        groups.append(group if g is None else group.model_copy(
            update={"mass_kg": group.mass_kg * g.mass_scale, "friction": group.friction * g.friction_scale}))
    table = scene.table.model_copy(update={"friction": scene.table.friction * perturbation.table_friction_scale})
    fields = {name: getattr(scene, name) for name in type(scene).model_fields}
    fields.update(objects=tuple(objects), particles=tuple(groups), table=table)
    return type(scene).model_validate(fields)


def perturb_scene(scene: SceneSpec, seed: Seed, settings: EvaluationWorldSettings = DEFAULT_EVALUATION_WORLD) -> SceneSpec:
    """The evaluation world for ``scene``: :func:`apply_perturbation` of :func:`draw_perturbation`.

    Perturbations are small, so objects are not checked for overlap here; run
    :func:`caster_core.scene.check_scene` on the result where objects start in contact
    (an object nested in a container, two boxes side by side).
    """
    return apply_perturbation(scene, draw_perturbation(scene, seed, settings))


# --- statistics ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RunOutcome:
    """The outcome of one executed trajectory: ``success`` True or False, or None when the run
    could not produce a trajectory to execute (no feasible candidate, a stage failed), which
    counts as a failure; ``reason`` says why, in words."""

    success: bool | None
    reason: str = ""

    def __post_init__(self) -> None:
        if self.success is not None and not isinstance(self.success, bool | np.bool_):
            raise BadInputError(f"RunOutcome.success must be True, False or None, got {self.success!r}",
                                "use None for a run that produced no trajectory")
        if self.success is not None:
            object.__setattr__(self, "success", bool(self.success))
        object.__setattr__(self, "reason", str(self.reason))

    @property
    def value(self) -> float:
        """1.0 for a success, else 0.0 (a run without a trajectory is a failure)."""
        return 1.0 if self.success else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"success": self.success, "reason": self.reason}


Run = RunOutcome | Sequence[RunOutcome]
"""One run: a single outcome, or the outcomes of the run's executed candidates."""


def _run_outcomes(run: Run) -> tuple[RunOutcome, ...]:
    if isinstance(run, RunOutcome):
        return (run,)
    outcomes = tuple(run)
    bad = [o for o in outcomes if not isinstance(o, RunOutcome)]
    if bad:
        raise BadInputError(f"a run is a RunOutcome or a sequence of them, got {type(bad[0]).__name__}",
                            "wrap each execution's result in RunOutcome(success, reason)")
    return outcomes


def run_score(run: Run) -> float:
    """A run's score in [0, 1]: the fraction of its outcomes that succeeded; 0 for a run with
    no outcome (nothing was executed)."""
    outcomes = _run_outcomes(run)
    return float(np.mean([o.value for o in outcomes])) if outcomes else 0.0


def standard_error(values: Sequence[float]) -> float:
    """Standard error of the mean of ``values``: the sample standard deviation (``n - 1`` in
    the denominator) over ``sqrt(n)``; 0 for a single value."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise BadInputError("standard_error needs at least one value", "summarize at least one run")
    if x.size == 1:
        return 0.0
    return float(np.std(x, ddof=1) / math.sqrt(x.size))


@dataclass(frozen=True)
class Summary:
    """One task's result: ``mean`` and ``standard_error`` of the ``run_scores`` (one per run,
    each in [0, 1]); ``num_executions`` executed trajectories in all; ``num_without_trajectory``
    outcomes that had no trajectory (counted as failures)."""

    task: str
    run_scores: tuple[float, ...]
    mean: float
    standard_error: float
    num_executions: int
    num_without_trajectory: int

    @property
    def num_runs(self) -> int:
        return len(self.run_scores)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task, "num_runs": self.num_runs, "mean": self.mean, "standard_error": self.standard_error,
            "run_scores": list(self.run_scores), "num_executions": self.num_executions,
            "num_without_trajectory": self.num_without_trajectory,
        }


def summarize(runs: Sequence[Run], task: str = "") -> Summary:
    """Mean and standard error (:func:`standard_error`) of the runs' scores (:func:`run_score`).

    Each item of ``runs`` is one optimization run: a :class:`RunOutcome`, or the outcomes of
    the candidates it executed (an empty sequence = a run that produced nothing = 0).
    """
    runs = list(runs)
    if not runs:
        raise BadInputError(f"no runs to summarize{f' for task {task!r}' if task else ''}",
                            "a run that produced no trajectory still counts: pass RunOutcome(None, reason)")
    outcomes = [_run_outcomes(r) for r in runs]
    scores = tuple(run_score(o) for o in outcomes)
    return Summary(
        task=task, run_scores=scores, mean=float(np.mean(scores)), standard_error=standard_error(scores),
        num_executions=sum(1 for run in outcomes for o in run if o.success is not None),
        num_without_trajectory=sum(1 for run in outcomes for o in run if o.success is None) + sum(1 for run in outcomes if not run),
    )


@dataclass(frozen=True)
class TaskAggregate:
    """Several tasks together (Table I's total row): ``mean`` and ``standard_error`` over every
    run of every task pooled, and ``mean_of_task_means``, each task weighing the same."""

    tasks: tuple[Summary, ...]
    mean: float
    standard_error: float
    mean_of_task_means: float

    @property
    def num_runs(self) -> int:
        return sum(s.num_runs for s in self.tasks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "num_tasks": len(self.tasks), "num_runs": self.num_runs, "mean": self.mean,
            "standard_error": self.standard_error, "mean_of_task_means": self.mean_of_task_means,
            "tasks": [s.to_dict() for s in self.tasks],
        }


def summarize_tasks(summaries: Sequence[Summary]) -> TaskAggregate:
    """Aggregate per-task :class:`Summary` objects (see :class:`TaskAggregate`)."""
    summaries = tuple(summaries)
    if not summaries:
        raise BadInputError("no tasks to aggregate", "summarize each task with summarize() first")
    scores = [score for s in summaries for score in s.run_scores]
    return TaskAggregate(
        tasks=summaries, mean=float(np.mean(scores)), standard_error=standard_error(scores),
        mean_of_task_means=float(np.mean([s.mean for s in summaries])),
    )
