"""colour_depth: contracts, description words, and masks on the MuJoCo twin's pictures."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.types import Observation
from caster_vision.segmentation.colours import colour_distance, parse
from caster_vision.specs import COLOUR_DEPTH

BANANA_IN_PAN = {"banana": "a yellow banana", "pan": "a black frying pan", "mug": "a white mug"}


@parametrize_with_contracts(COLOUR_DEPTH)
def test_colour_depth_contract(contract) -> None:
    contract()


def test_descriptions_give_colours_places_and_sizes() -> None:
    d = parse("The tall, dark green bucket on the left")
    assert d.colours_rgb.shape == (1, 3) and d.colours_rgb[0, 1] < 170  # darker than plain green
    assert d.places == ((0, 1),) and d.sizes == (("height", 1),)
    assert parse("a white and blue striped box").colours_rgb.shape == (2, 3)
    assert not parse("a slice of bread").has_colour


def test_a_shaded_surface_is_nearest_its_own_colour_word() -> None:
    words = np.concatenate([parse(w).colours_rgb for w in ("red", "green", "black", "white")])
    shadowed_red, lit_white, grey_white = (90, 18, 18), (250, 250, 248), (150, 150, 152)
    distance = colour_distance(np.array([shadowed_red, lit_white, grey_white], float), words, 0.35, (0.12, 1.25))
    assert list(distance.argmin(axis=1)) == [0, 3, 3]


@pytest.fixture(scope="module")
def banana_in_pan() -> Observation:
    registry = Registry.discover()
    simulator = registry.create("simulator", "mujoco")
    simulator.load(registry.create("task_suite", "paper").load("banana_in_pan").scene)
    return simulator.render("front")


def iou(observation: Observation, name: str, mask: np.ndarray) -> float:
    truth = observation.segmentation == {v: k for k, v in observation.labels.items()}[name]
    return float((truth & mask).sum() / (truth | mask).sum())


def test_the_objects_of_a_rendered_task_are_found_by_their_descriptions(banana_in_pan: Observation) -> None:
    masks = COLOUR_DEPTH.create().segment(banana_in_pan, BANANA_IN_PAN)
    assert {name: iou(banana_in_pan, name, masks[name]) for name in BANANA_IN_PAN} == {
        name: pytest.approx(1.0, abs=0.1) for name in BANANA_IN_PAN}


def test_without_colour_words_objects_take_what_is_left_and_an_absent_colour_finds_nothing(banana_in_pan: Observation) -> None:
    masks = COLOUR_DEPTH.create().segment(banana_in_pan, {**BANANA_IN_PAN, "mug": "mug", "ghost": "a purple ghost"})
    assert iou(banana_in_pan, "mug", masks["mug"]) > 0.9
    assert not masks["ghost"].any()


def test_no_table_in_the_picture_gives_empty_masks() -> None:
    from caster_core.testing.fixtures import tiny_observation

    masks = COLOUR_DEPTH.create().segment(tiny_observation(), {"block": "a red block"})
    assert masks["block"].shape == (48, 64) and not masks["block"].any()
