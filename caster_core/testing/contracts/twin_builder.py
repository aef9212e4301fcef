"""Checks for TwinBuilders, on the tiny scene rendered in code with its segmentation."""

from __future__ import annotations

import numpy as np

from caster_core.geometry import is_valid_pose
from caster_core.plugin import Kind
from caster_core.specs import SceneSpec
from caster_core.testing.contracts.base import (
    CheckContext,
    contract,
    expect_clear_error,
    require,
)
from caster_core.testing.fixtures import tiny_scene
from caster_core.testing.synthetic import render_scene
from caster_core.types import Observation

PLACEMENT_TOLERANCE_M = 0.05
"""Largest distance (m) of a built object's position from the true object centre."""


def _case() -> tuple[Observation, dict[str, np.ndarray]]:
    """The tiny scene from its front camera, masks from the render's segmentation, and an
    all-false mask for an object that is not there."""
    observation = render_scene(tiny_scene(), "front", texture_seed=0)
    assert observation.segmentation is not None
    masks = {name: observation.segmentation == index for index, name in observation.labels.items()}
    masks["ghost"] = np.zeros(observation.rgb.shape[:2], bool)
    return observation, masks


@contract(Kind.TWIN_BUILDER)
def builds_masked_objects(ctx: CheckContext) -> None:
    """build returns a SceneSpec with one object per non-empty mask, named after it, with
    valid poses."""
    observation, masks = _case()
    scene = ctx.build().build(observation, masks)
    require(isinstance(scene, SceneSpec), f"build returned a {type(scene).__name__}, not a SceneSpec")
    expected = sorted(name for name, mask in masks.items() if mask.any())
    require(sorted(scene.object_names()) == expected, f"objects {sorted(scene.object_names())}, expected {expected}")
    require(all(is_valid_pose(np.asarray(o.pose)) for o in scene.objects), "an object pose is not a valid pose")


@contract(Kind.TWIN_BUILDER)
def places_objects_where_seen(ctx: CheckContext) -> None:
    """Each built object is within 5 cm of the true centre of the object its mask shows."""
    observation, masks = _case()
    scene = ctx.build().build(observation, masks)
    truth = {o.name: np.asarray(o.pose[:3]) for o in tiny_scene().objects}
    for obj in scene.objects:
        if obj.name not in truth:
            continue
        error = float(np.linalg.norm(np.asarray(obj.pose[:3]) - truth[obj.name]))
        require(error <= PLACEMENT_TOLERANCE_M, f"'{obj.name}' is {error * 100:.1f} cm from where the picture shows it")


@contract(Kind.TWIN_BUILDER)
def deterministic(ctx: CheckContext) -> None:
    """The same picture and masks give the same scene twice, and from a fresh instance."""
    observation, masks = _case()
    first, second = ctx.build(), ctx.build()
    a = first.build(observation, masks)
    require(a == first.build(observation, masks) and a == second.build(observation, masks), "build is not the same every time")


@contract(Kind.TWIN_BUILDER)
def mismatched_mask_is_a_clear_error(ctx: CheckContext) -> None:
    """A mask of another size than the observation raises an error naming the mask."""
    observation, _ = _case()
    H, W = observation.rgb.shape[:2]
    expect_clear_error(
        lambda: ctx.build().build(observation, {"wrong_size": np.ones((H + 1, W), bool)}), "a mask of the wrong size", "wrong_size"
    )
