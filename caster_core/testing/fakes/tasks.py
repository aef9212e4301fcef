"""Fake task-side plugins: a task suite, a relation proposer and a twin builder."""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.camera import back_project
from caster_core.errors import BadInputError, UnknownPluginError
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import (
    BoxShape,
    CameraSpec,
    EmptyConfig,
    ObjectSpec,
    PluginConfig,
    SceneSpec,
    TaskSpec,
)
from caster_core.testing.fixtures import tiny_task
from caster_core.types import Observation, Relation

# --- task suite -------------------------------------------------------------------------------


class FakeTaskSuite:
    """One task, ``tiny_block_in_bowl`` (:func:`caster_core.testing.fixtures.tiny_task`)."""

    _TASKS = {"tiny_block_in_bowl": tiny_task}

    def __init__(self, config: EmptyConfig) -> None:
        self.config = config

    def names(self) -> tuple[str, ...]:
        return tuple(sorted(self._TASKS))

    def load(self, name: str) -> TaskSpec:
        if name not in self._TASKS:
            close = difflib.get_close_matches(name, list(self._TASKS), n=1, cutoff=0.5)
            hint = (f"did you mean '{close[0]}'? " if close else "") + "this suite has: " + ", ".join(self.names())
            raise UnknownPluginError(f"no task named '{name}' in the fake task suite; known: {', '.join(self.names())}", hint)
        return self._TASKS[name]()


FAKE_TASK_SUITE = PluginSpec(
    kind=Kind.TASK_SUITE,
    name="fake_tasks",
    factory=FakeTaskSuite,
    config=EmptyConfig,
    summary="Test fake: the tiny block-in-bowl task.",
)


# --- relations --------------------------------------------------------------------------------


class FakeRelationProposerConfig(PluginConfig):
    dimensions: tuple[Literal["x", "y", "z", "rotation"], ...] = Field(
        default=("x", "y", "z"), min_length=1,
        description="Dimensions of the proposed relation when the task names none.",
    )


def relations_of(task: TaskSpec, dimensions: tuple[str, ...] = ("x", "y", "z")) -> tuple[Relation, ...]:
    """The task's own relations; without any, its first target relative to its first context
    object (or the world frame) along ``dimensions``."""
    if task.relations:
        return tuple(Relation(r.target, r.context, tuple(r.dimensions)) for r in task.relations)
    return (Relation(task.targets[0], task.context[0] if task.context else None, dimensions),)


class FakeRelationProposer:
    """Reads relations off the task (:func:`relations_of`)."""

    def __init__(self, config: FakeRelationProposerConfig) -> None:
        self.config = config

    def propose(self, task: TaskSpec) -> tuple[Relation, ...]:
        return relations_of(task, self.config.dimensions)


FAKE_RELATION_PROPOSER = PluginSpec(
    kind=Kind.RELATION_PROPOSER,
    name="fake_relations",
    factory=FakeRelationProposer,
    config=FakeRelationProposerConfig,
    summary="Test fake: the task's relations, else first target relative to first context.",
)


# --- twin building ----------------------------------------------------------------------------


class FakeTwinBuilderConfig(PluginConfig):
    mass_kg: float = Field(default=0.1, gt=0, description="Mass given to every object (kg).")
    min_size_m: float = Field(default=0.01, gt=0, description="Smallest box edge (m).")
    max_size_m: float = Field(default=0.5, gt=0, description="Largest box edge (m).")


class FakeTwinBuilder:
    """One box per non-empty mask: centred on the back-projection (``X_WC``) of the mask's
    centroid at its median observed depth, with an edge equal to the mask's larger image
    extent at that depth (clamped), the mask's mean colour, axis-aligned in ``W``. The scene's
    one camera, ``observation``, is the observation's. Empty masks, or masks without any
    known depth, give no object."""

    def __init__(self, config: FakeTwinBuilderConfig) -> None:
        self.config = config

    def build(self, observation: Observation, masks: Mapping[str, NDArray[np.bool_]]) -> SceneSpec:
        H, W = observation.rgb.shape[:2]
        intrinsics = observation.intrinsics
        objects = []
        for name, mask in masks.items():
            mask = np.asarray(mask)
            if mask.shape != (H, W):
                raise BadInputError(f"mask '{name}' is {mask.shape}, the observation is {(H, W)}")
            mask = mask.astype(bool) & (observation.depth > 0)
            if not mask.any():
                continue
            rows, cols = np.nonzero(mask)
            z = float(np.median(observation.depth[mask]))
            centre = back_project(np.array([[cols.mean(), rows.mean()]]), np.array([z]), intrinsics, observation.X_WC)[0]
            extent_px = max(cols.max() - cols.min() + 1, rows.max() - rows.min() + 1)
            edge = float(np.clip(extent_px * z / intrinsics.fx, self.config.min_size_m, self.config.max_size_m))
            r, g, b = (float(c) for c in observation.rgb[mask].mean(axis=0) / 255.0)
            x, y, z_W = (float(c) for c in centre)
            objects.append(ObjectSpec(
                name=name,
                shape=BoxShape(type="box", size=(edge, edge, edge)),
                pose=(x, y, z_W, 1.0, 0.0, 0.0, 0.0),
                mass_kg=self.config.mass_kg,
                rgba=(r, g, b, 1.0),
            ))
        position, ahead = observation.X_WC[:3, 3], observation.X_WC[:3, 3] + observation.X_WC[:3, 2]
        camera = CameraSpec(
            name="observation", width=W, height=H,
            fovy_deg=float(np.rad2deg(2.0 * np.arctan(0.5 * H / intrinsics.fy))),
            position=(float(position[0]), float(position[1]), float(position[2])),
            look_at=(float(ahead[0]), float(ahead[1]), float(ahead[2])),
        )
        return SceneSpec(objects=tuple(objects), cameras=(camera,))


FAKE_TWIN_BUILDER = PluginSpec(
    kind=Kind.TWIN_BUILDER,
    name="fake_twin",
    factory=FakeTwinBuilder,
    config=FakeTwinBuilderConfig,
    summary="Test fake: one box per mask, placed by back-projecting the mask centroid.",
)
