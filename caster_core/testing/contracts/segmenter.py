"""Checks for Segmenters, on observations rendered in code."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.fixtures import TINY_DESCRIPTIONS, tiny_observation, tiny_scene
from caster_core.testing.synthetic import render_scene
from caster_core.types import Observation


def _cases() -> tuple[tuple[str, Observation], ...]:
    """The tiny scene rendered with segmentation, and a picture without any."""
    return (("rendered tiny scene", render_scene(tiny_scene(), "front", texture_seed=0)), ("textured plane", tiny_observation()))


def _objects(*extra: str) -> dict[str, str]:
    """The tiny scene's objects with their descriptions (name -> words), plus ``extra`` names
    described by themselves."""
    return {**TINY_DESCRIPTIONS, **{name: name.replace("_", " ") for name in extra}}


@contract(Kind.SEGMENTER)
def masks_per_name(ctx: CheckContext) -> None:
    """segment returns one bool (H, W) mask for exactly each requested name."""
    segmenter = ctx.build()
    names = list(_objects())
    for what, observation in _cases():
        masks = segmenter.segment(observation, _objects())
        require(isinstance(masks, Mapping), f"{what}: segment returned a {type(masks).__name__}, not a mapping")
        require(sorted(masks) == sorted(names), f"{what}: asked for {names}, got masks for {sorted(masks)}")
        for name, mask in masks.items():
            mask = np.asarray(mask)
            require(mask.dtype == np.bool_, f"{what}: mask '{name}' is {mask.dtype}, expected bool")
            require(mask.shape == observation.rgb.shape[:2], f"{what}: mask '{name}' is {mask.shape}, expected {observation.rgb.shape[:2]}")


@contract(Kind.SEGMENTER)
def missing_object_gives_empty_mask(ctx: CheckContext) -> None:
    """A name that is not in the picture maps to an all-false (H, W) mask."""
    segmenter = ctx.build()
    observation = render_scene(tiny_scene(), "front", texture_seed=0)
    masks = segmenter.segment(observation, {"block": TINY_DESCRIPTIONS["block"], "no_such_object": "a green giraffe"})
    require("no_such_object" in masks, f"no mask for 'no_such_object' (got {sorted(masks)}); a missing object maps to an all-false mask")
    mask = np.asarray(masks["no_such_object"])
    require(mask.shape == observation.rgb.shape[:2], f"the missing object's mask is {mask.shape}")
    require(not mask.any(), f"the missing object's mask has {int(mask.sum())} pixels set")


@contract(Kind.SEGMENTER)
def deterministic(ctx: CheckContext) -> None:
    """The same picture and names give the same masks twice, and from a fresh instance."""
    first, second = ctx.build(), ctx.build()
    objects = _objects()
    for what, observation in _cases():
        a = first.segment(observation, objects)
        for other, label in ((first.segment(observation, objects), "two calls"), (second.segment(observation, objects), "a fresh instance")):
            same = sorted(a) == sorted(other) and all(np.array_equal(a[n], other[n]) for n in a)
            require(same, f"{what}: {label} gave different masks")
