"""Tiny inputs generated in code for contract checks and tests; nothing is read from disk."""

from __future__ import annotations

import numpy as np

from caster_core.predicates import AllPredicate, MaxForcePredicate, NothingOffTablePredicate, OnTopPredicate
from caster_core.scene import look_at_matrix
from caster_core.specs import (
    BoxShape,
    CameraSpec,
    CylinderShape,
    ObjectSpec,
    RelationSpec,
    SceneSpec,
    TaskSpec,
)
from caster_core.types import CameraIntrinsics, Observation


def tiny_scene() -> SceneSpec:
    """A table with a 5 cm block, a bowl-sized cylinder and a mug to leave alone."""
    return SceneSpec(
        objects=(
            ObjectSpec(name="block", shape=BoxShape(type="box", size=(0.05, 0.05, 0.05)),
                       pose=(0.45, -0.10, 0.025, 1.0, 0.0, 0.0, 0.0), mass_kg=0.1, rgba=(0.8, 0.2, 0.2, 1.0)),
            ObjectSpec(name="bowl", shape=CylinderShape(type="cylinder", radius=0.08, height=0.04),
                       pose=(0.50, 0.15, 0.02, 1.0, 0.0, 0.0, 0.0), mass_kg=0.3, rgba=(0.2, 0.4, 0.8, 1.0)),
            ObjectSpec(name="mug", shape=CylinderShape(type="cylinder", radius=0.04, height=0.10),
                       pose=(0.65, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0), mass_kg=0.3, rgba=(0.9, 0.9, 0.3, 1.0)),
        ),
        cameras=(CameraSpec(name="front", width=64, height=48, position=(1.2, 0.0, 0.6), look_at=(0.5, 0.0, 0.0)),),
    )


TINY_DESCRIPTIONS = {"block": "a red block", "bowl": "a blue bowl", "mug": "a yellow mug"}
"""What the tiny scene's objects look like, in words (a task's ``descriptions``)."""


def tiny_task() -> TaskSpec:
    """Put the block in the bowl without touching the mug: success is the block resting on
    the bowl (a solid cylinder here), no more than the allowed force on the mug, and nothing
    off the table."""
    return TaskSpec(
        name="tiny_block_in_bowl",
        prompt="a person puts the red block into the blue bowl",
        scene=tiny_scene(),
        targets=("block",),
        context=("bowl",),
        irrelevant=("mug",),
        descriptions=TINY_DESCRIPTIONS,
        relations=(RelationSpec(target="block", context="bowl", dimensions=("x", "y", "z")),),
        success=AllPredicate(type="all", of=(
            OnTopPredicate(type="on_top", object="block", support="bowl"),
            MaxForcePredicate(type="max_force"),
            NothingOffTablePredicate(type="nothing_off_table"),
        )),
        horizon_s=1.0,
    )


def tiny_observation(width: int = 64, height: int = 48, seed: int = 0) -> Observation:
    """A textured RGB-D picture of a plane 1 m in front of a camera looking along world -x."""
    rng = np.random.default_rng(seed)
    texture = rng.integers(40, 216, size=(height // 4 + 1, width // 4 + 1, 3), dtype=np.uint8)
    rgb = np.repeat(np.repeat(texture, 4, axis=0), 4, axis=1)[:height, :width]
    depth = np.full((height, width), 1.0, dtype=np.float32)
    X_WC = look_at_matrix(np.array([1.5, 0.0, 0.5]), np.array([0.5, 0.0, 0.5]))
    return Observation(
        rgb=rgb,
        depth=depth,
        intrinsics=CameraIntrinsics.from_fov(width, height, np.deg2rad(45.0)),
        X_WC=X_WC,
    )


def tiny_pipeline_spec(name: str, optimizer: dict[str, object] | None = None, *, task: str = "tiny_block_in_bowl",
                       num_videos: int = 2, validator: bool = True) -> dict[str, object]:
    """A pipeline spec (as YAML data) that runs in seconds: the fakes of
    :mod:`caster_core.testing.fakes` for videos, validation, tracks and features, the real
    ``mujoco`` twin, 72 frames at 24 fps, 2 runs of 2 executions. ``optimizer`` defaults to a
    one-iteration ``cem`` of 4 candidates."""
    stages: dict[str, object] = {"simulator": {"plugin": "mujoco"}, "video_generator": {"plugin": "fake_video"}}
    if validator:
        stages["validator"] = {"plugin": "fake_validator"}
    stages |= {"tracker": {"plugin": "fake_tracker"}, "feature_extractor": {"plugin": "fake_features"},
               "optimizer": optimizer or {"plugin": "cem", "population": 4, "iterations": 1}}
    return {"format": 1, "name": name, "seed": 0, "task": task, "num_videos": num_videos,
            "clock": {"num_frames": 72, "fps": 24}, "transfer": {"runs": 2, "executions": 2, "control_points": 6},
            "stages": stages}
