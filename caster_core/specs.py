"""User-facing specs: pydantic v2 models for plugin configs, scenes, tasks and pipelines.

Every model forbids unknown fields and describes every field, so the generated JSON Schemas in
``schemas/`` document the formats and editors can validate YAML. The pipeline's ``stages`` block
is typed per installed plugin at run time (see :mod:`caster_core.pipeline.spec`); here it is a
plain mapping. The scene format lives in :mod:`caster_core.scene` and is re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_serializer, model_validator

from caster_core.evaluation import EvaluationWorldSettings
from caster_core.predicates import Predicate, predicate_problems
from caster_core.scene import (  # noqa: F401  (the scene format, re-exported for `from caster_core.specs import ...`)
    CONTAINER_TYPES,
    PRIMITIVE_TYPES,
    BasketShape,
    BowlShape,
    BoxShape,
    BucketShape,
    CameraSpec,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    FieldError,
    HingeSpec,
    ImageTexture,
    IntrinsicsSpec,
    MeshShape,
    ObjectSpec,
    PanShape,
    ParticleGroup,
    ProceduralTexture,
    RegionSpec,
    RobotSpec,
    SceneSpec,
    Shape,
    SphereShape,
    TableSpec,
    Texture,
    ToasterShape,
    TrayShape,
)
from caster_core.specbase import FORMAT_VERSION, IDENTITY_POSE7, Pose7, StrictModel, Vec3  # noqa: F401
from caster_core.yamlio import format_location


class PluginConfig(StrictModel):
    """Base of every plugin's config. Subclass it and describe every field."""


class EmptyConfig(PluginConfig):
    """Config of a plugin that takes no settings."""


# --- tasks ------------------------------------------------------------------------------------


class RelationSpec(StrictModel):
    target: str = Field(description="Object whose motion matters.")
    context: str | None = Field(default=None, description="Reference object; null = the world frame.")
    dimensions: tuple[Literal["x", "y", "z", "rotation"], ...] = Field(
        default=("x", "y", "z", "rotation"), description="Which parts of the relative pose matter."
    )


class ConstraintsSpec(StrictModel):
    max_force_n: float = Field(
        default=20.0, gt=0, description="Largest allowed contact force on task-irrelevant objects (N)."
    )
    joint_limits: bool = Field(default=True, description="Reject trajectories that violate joint limits.")


class ClockSpec(StrictModel):
    """The video clock: ``num_frames`` frames at ``fps``, frame ``t`` at ``t / fps`` seconds."""

    num_frames: int = Field(default=121, ge=2, description="Frames per video.")
    fps: float = Field(default=24.0, gt=0, description="Frames per second of the video clock.")

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame (s): ``(num_frames - 1) / fps``."""
        return (self.num_frames - 1) / self.fps

    def times_s(self) -> np.ndarray:
        """The frame times ``(num_frames,)`` (s), the first at 0."""
        return np.arange(self.num_frames) / self.fps


class TaskSpec(StrictModel):
    """A task: words, a scene, which objects play which role, and how success is judged."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Task format version.")
    name: str = Field(min_length=1, description="Task name.")
    prompt: str = Field(min_length=1, description="What the video model is asked to show.")
    scene: SceneSpec = Field(description="The scene the task takes place in.")
    targets: tuple[str, ...] = Field(min_length=1, description="Objects the task moves.")
    context: tuple[str, ...] = Field(default=(), description="Objects the targets relate to.")
    irrelevant: tuple[str, ...] = Field(default=(), description="Objects that must not be disturbed.")
    descriptions: dict[str, str] = Field(
        default_factory=dict,
        description="What objects look like, in words (name -> 'a yellow banana'; a scene object or a particle group), "
                    "for segmenters that find them by description; an object without one is described by its name, "
                    "a name that is not in the scene is not used.",
    )
    relations: tuple[RelationSpec, ...] = Field(default=(), description="Relations that matter, with dimensions.")
    success: Predicate | None = Field(
        default=None, description="Success predicate, judged on a rollout's object poses (see docs/tasks.md); null = none."
    )
    constraints: ConstraintsSpec = Field(default_factory=ConstraintsSpec, description="Feasibility limits.")
    clock: ClockSpec = Field(
        default_factory=ClockSpec, description="The task's video clock: frames of its videos, tracks and rollouts."
    )
    horizon_s: float = Field(
        default=5.0, gt=0,
        description="When the task should be done (s on the clock); at most the clock's duration, the rest lets the scene settle.",
    )

    @property
    def handled_objects(self) -> tuple[str, ...]:
        """The objects a robot handles: the targets that are not particles (those ride in a
        vessel that is handled)."""
        particles = self.scene.all_particle_names()
        return tuple(name for name in self.targets if name not in particles)

    @model_serializer(mode="wrap")
    def _without_empty_descriptions(self, handler: Any) -> Any:
        """Leave ``descriptions`` out while it is empty, so task files and task hashes from
        before the field existed stay as they were."""
        data = handler(self)
        if isinstance(data, dict) and not self.descriptions:
            data.pop("descriptions", None)
        return data

    def object_descriptions(self) -> dict[str, str]:
        """Every scene object's description (name -> words), as a Segmenter takes them: the
        task's own, else its particle group's, else the name with spaces for underscores."""
        groups = {name: group.name for group in self.scene.particles for name in group.names()}
        return {name: self.descriptions.get(name) or self.descriptions.get(groups.get(name, ""))
                or name.replace("_", " ") for name in self.scene.object_names()}

    @model_validator(mode="after")
    def _roles_name_scene_objects(self) -> TaskSpec:
        known = set(self.scene.object_names())
        named = [*self.targets, *self.context, *self.irrelevant]
        named += [r.target for r in self.relations] + [r.context for r in self.relations if r.context]
        unknown = sorted(set(named) - known)
        if unknown:
            raise ValueError(f"names {unknown} are not objects of the scene ({sorted(known)})")
        if self.horizon_s > self.clock.duration_s + 1e-9:
            raise _field_error(("horizon_s",), f"{self.horizon_s} s is longer than the clock's duration "
                               f"({self.clock.num_frames} frames at {self.clock.fps:g} fps = {self.clock.duration_s:g} s)")
        if self.success is not None:
            problems = predicate_problems(self.success, self)
            if problems:
                loc, reason = problems[0]
                raise _field_error(("success", *loc), reason)
        return self


def _field_error(loc: tuple[str | int, ...], reason: str) -> FieldError:
    """A :class:`FieldError` whose text also names the field, for errors seen outside the
    YAML loader (which prints the path itself)."""
    error = FieldError(loc, reason)
    error.args = (f"{format_location(loc)}: {reason}",)
    return error


# --- pipelines --------------------------------------------------------------------------------


class SearchBox(StrictModel):
    """How far a searching optimizer may change a video's seed (symmetric bounds of the
    decision vector of :class:`caster_core.residual.ResidualParameterization`)."""

    position_m: float = Field(default=0.10, ge=0, description="Largest change of a control point's TCP position, per axis (m).")
    rotation_rad: float = Field(default=0.35, ge=0, description="Largest change of a control point's TCP rotation vector, per axis (rad).")
    time_s: float = Field(default=0.5, ge=0, description="Largest shift of a grasp's opening time (s).")


class TransferSpec(StrictModel):
    """How the optimizer stage turns retained videos into executed robot trajectories: the
    evaluation protocol of docs/evaluation.md (video-seeded runs, selection, evaluation world)."""

    runs: int = Field(default=7, ge=1, description="Optimization runs; run r is seeded by the r-th retained video (fewer videos: the rest fail).")
    control_points: int = Field(default=12, ge=2, description="Control points P of the spline that changes the seeded end-effector path (D = 6 P + 1 per grasp).")
    search_box: SearchBox = Field(default_factory=SearchBox, description="How far a searching optimizer may change the seed.")
    grasp_trials: int = Field(
        default=4, ge=1,
        description="Methods with a physics check (a searching optimizer) roll the seed out in the twin and try up to this many grasps per carried object until one holds.",
    )
    executions: int = Field(default=3, ge=1, description="Trajectories per run drawn from the feasible lowest-cost quantile and executed once each.")
    quantile: float = Field(default=0.25, gt=0, le=1, description="Share of the feasible final population, cheapest first, that executions are drawn from.")
    evaluation_world: EvaluationWorldSettings = Field(
        default_factory=EvaluationWorldSettings,
        description="How each execution's world differs from the optimization twin (object poses, masses, frictions).",
    )
    render: bool = Field(default=True, description="Render the best executed trajectory in its evaluation world to an mp4.")


class PipelineSpec(StrictModel):
    """A pipeline run: the task, the clock, the seeds, and one plugin block per stage."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Pipeline format version.")
    name: str = Field(min_length=1, description="Pipeline name, used in logs and the manifest.")
    seed: int = Field(
        default=0, ge=0, description="Base seed of the optimization stages (video seeds: first_video_seed and num_videos)."
    )
    task: str | Path = Field(description="A task by name from an installed suite, or a path to a task YAML.")
    observation: Path | None = Field(
        default=None, description="Observation file (.npz with rgb, depth, K, X_WC); null = render the twin."
    )
    num_videos: int = Field(default=20, ge=1, description="Videos to generate; their seeds are first_video_seed .. first_video_seed + N - 1.")
    first_video_seed: int = Field(
        default=0, ge=0,
        description="Seed of the first video. The bench scores seeds 0..N-1; settings are chosen on others (e.g. 100..119).",
    )
    clock: ClockSpec | None = Field(default=None, description="The video clock; null = the task's clock.")
    transfer: TransferSpec = Field(
        default_factory=TransferSpec, description="Runs, selection and evaluation world of the optimizer stage."
    )
    stages: dict[str, Any] = Field(
        description="One block per stage: {plugin: NAME, ...that plugin's config}."
    )
