"""User-facing specs: pydantic v2 models for plugin configs, scenes, tasks and pipelines.

Every model forbids unknown fields and describes every field, so the generated JSON Schemas in
``schemas/`` document the formats and editors can validate YAML. The pipeline's ``stages`` block
is typed per installed plugin at run time (see :mod:`caster_core.pipeline.spec`); here it is a
plain mapping.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

FORMAT_VERSION = 1

Vec3 = Annotated[tuple[float, float, float], Field(description="x, y, z")]
Pose7 = Annotated[
    tuple[float, float, float, float, float, float, float],
    Field(description="[x, y, z, qw, qx, qy, qz]: position (m) and scalar-first unit quaternion"),
]
IDENTITY_POSE7 = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


class StrictModel(BaseModel):
    """Base of every spec: unknown fields are errors, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        undocumented = [name for name, f in cls.model_fields.items() if not f.description]
        if undocumented:
            raise TypeError(f"{cls.__qualname__}: every field needs a description; missing: {undocumented}")


class PluginConfig(StrictModel):
    """Base of every plugin's config. Subclass it and describe every field."""


class EmptyConfig(PluginConfig):
    """Config of a plugin that takes no settings."""


# --- scenes -----------------------------------------------------------------------------------


class BoxShape(StrictModel):
    type: Literal["box"] = Field(description="Shape tag.")
    size: Vec3 = Field(description="Full edge lengths along the object's x, y, z (m).")


class CylinderShape(StrictModel):
    type: Literal["cylinder"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")
    height: float = Field(gt=0, description="Full height along the object's z (m).")


class CapsuleShape(StrictModel):
    type: Literal["capsule"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")
    length: float = Field(gt=0, description="Length of the cylindrical part along z (m).")


class SphereShape(StrictModel):
    type: Literal["sphere"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")


class EllipsoidShape(StrictModel):
    type: Literal["ellipsoid"] = Field(description="Shape tag.")
    radii: Vec3 = Field(description="Semi-axes along the object's x, y, z (m).")


class MeshShape(StrictModel):
    type: Literal["mesh"] = Field(description="Shape tag.")
    path: Path = Field(description="Mesh file (STL, OBJ, ...), relative to the scene file.")
    scale: float = Field(default=1.0, gt=0, description="Uniform scale applied to the mesh.")
    convex_decomposition: bool = Field(
        default=False, description="Split a concave mesh into convex parts for collision."
    )


Shape = Annotated[
    BoxShape | CylinderShape | CapsuleShape | SphereShape | EllipsoidShape | MeshShape,
    Field(discriminator="type"),
]


class ObjectSpec(StrictModel):
    """A rigid object on the table."""

    name: str = Field(min_length=1, description="Unique object name, used by tasks and tracks.")
    shape: Shape = Field(description="Geometry of the object.")
    pose: Pose7 = Field(description="Initial pose X_WO in the world frame.")
    mass_kg: float = Field(default=0.1, gt=0, description="Mass (kg).")
    friction: float = Field(default=1.0, ge=0, description="Sliding friction coefficient.")
    rgba: tuple[float, float, float, float] = Field(
        default=(0.7, 0.7, 0.7, 1.0), description="Colour, components in [0, 1]."
    )
    fixed: bool = Field(default=False, description="A fixture welded to the world (does not move).")


class TableSpec(StrictModel):
    size: tuple[float, float] = Field(default=(1.2, 0.8), description="Table top extent in x, y (m).")
    center: tuple[float, float] = Field(default=(0.5, 0.0), description="Table top centre in W, x, y (m).")
    height: float = Field(default=0.0, description="Height of the table top in W (m).")
    friction: float = Field(default=1.0, ge=0, description="Sliding friction of the top.")


class RobotSpec(StrictModel):
    name: str = Field(default="panda", description="Robot model by name (the Franka Panda for now).")
    base_pose: Pose7 = Field(default=IDENTITY_POSE7, description="X_WB, the robot base in the world frame.")


class CameraSpec(StrictModel):
    """A named pinhole camera; OpenCV axes (x right, y down, z forward)."""

    name: str = Field(min_length=1, description="Camera name.")
    width: int = Field(default=640, gt=0, description="Image width (px).")
    height: int = Field(default=480, gt=0, description="Image height (px).")
    fovy_deg: float = Field(default=45.0, gt=0, lt=180, description="Vertical field of view (deg).")
    position: Vec3 = Field(description="Camera centre in W (m).")
    look_at: Vec3 = Field(description="Point in W the optical axis passes through (m).")


class SceneSpec(StrictModel):
    """A tabletop scene: the robot, the table, objects and cameras, all in the world frame W."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Scene format version.")
    robot: RobotSpec = Field(default_factory=RobotSpec, description="The robot arm.")
    table: TableSpec = Field(default_factory=TableSpec, description="The table.")
    objects: tuple[ObjectSpec, ...] = Field(default=(), description="Objects in the scene.")
    cameras: tuple[CameraSpec, ...] = Field(default=(), description="Named cameras.")

    @model_validator(mode="after")
    def _unique_names(self) -> SceneSpec:
        for what, items in (("object", self.objects), ("camera", self.cameras)):
            names = [item.name for item in items]
            duplicates = sorted({n for n in names if names.count(n) > 1})
            if duplicates:
                raise ValueError(f"duplicate {what} names: {duplicates}")
        return self

    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)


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


class TaskSpec(StrictModel):
    """A task: words, a scene, which objects play which role, and how success is judged."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Task format version.")
    name: str = Field(min_length=1, description="Task name.")
    prompt: str = Field(min_length=1, description="What the video model is asked to show.")
    scene: SceneSpec = Field(description="The scene the task takes place in.")
    targets: tuple[str, ...] = Field(min_length=1, description="Objects the task moves.")
    context: tuple[str, ...] = Field(default=(), description="Objects the targets relate to.")
    irrelevant: tuple[str, ...] = Field(default=(), description="Objects that must not be disturbed.")
    relations: tuple[RelationSpec, ...] = Field(default=(), description="Relations that matter, with dimensions.")
    success: dict[str, Any] | None = Field(
        default=None, description="Declarative success predicate (see docs/tasks.md)."
    )
    constraints: ConstraintsSpec = Field(default_factory=ConstraintsSpec, description="Feasibility limits.")
    horizon_s: float = Field(default=5.0, gt=0, description="Task duration on the video clock (s).")

    @model_validator(mode="after")
    def _roles_name_scene_objects(self) -> TaskSpec:
        known = set(self.scene.object_names())
        named = [*self.targets, *self.context, *self.irrelevant]
        named += [r.target for r in self.relations] + [r.context for r in self.relations if r.context]
        unknown = sorted(set(named) - known)
        if unknown:
            raise ValueError(f"names {unknown} are not objects of the scene ({sorted(known)})")
        return self


# --- pipelines --------------------------------------------------------------------------------


class ClockSpec(StrictModel):
    num_frames: int = Field(default=121, ge=2, description="Frames per video.")
    fps: float = Field(default=24.0, gt=0, description="Frames per second of the video clock.")


class PipelineSpec(StrictModel):
    """A pipeline run: the task, the clock, the seeds, and one plugin block per stage."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Pipeline format version.")
    name: str = Field(min_length=1, description="Pipeline name, used in logs and the manifest.")
    seed: int = Field(
        default=0, ge=0, description="Base seed of the optimization stages; video seeds are always 0..num_videos-1."
    )
    task: str | Path = Field(description="A task by name from an installed suite, or a path to a task YAML.")
    observation: Path | None = Field(
        default=None, description="Observation file (.npz with rgb, depth, K, X_WC); null = render the twin."
    )
    num_videos: int = Field(default=20, ge=1, description="Videos to generate; their seeds are 0..N-1.")
    clock: ClockSpec = Field(default_factory=ClockSpec, description="The video clock.")
    stages: dict[str, Any] = Field(
        description="One block per stage: {plugin: NAME, ...that plugin's config}."
    )
