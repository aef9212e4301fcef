"""Keeping samples in the box and checking inputs."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.types import Bounds
from caster_optim.common import check_init, check_seed, into_bounds

UNIT = Bounds(lower=np.array([0.0, -1.0]), upper=np.array([1.0, 3.0]))


def test_reflect_mirrors_at_the_faces() -> None:
    x = np.array([[1.2, -1.5], [-0.3, 3.5], [2.5, 8.5], [-1.2, -9.0]])
    expected = np.array([[0.8, -0.5], [0.3, 2.5], [0.5, 0.5], [0.8, -1.0]])  # -9: up 8 = 7, down at 3 = -1
    assert np.allclose(into_bounds(x, UNIT, "reflect"), expected)


def test_clip_puts_samples_on_the_faces() -> None:
    x = np.array([[1.2, -1.5], [-0.3, 3.5]])
    assert into_bounds(x, UNIT, "clip").tolist() == [[1.0, -1.0], [0.0, 3.0]]


@pytest.mark.parametrize("mode", ["reflect", "clip"])
def test_inside_points_are_untouched_and_results_always_inside(mode: str) -> None:
    rng = np.random.default_rng(0)
    inside = rng.uniform(UNIT.lower, UNIT.upper, size=(100, 2))
    assert np.array_equal(into_bounds(inside, UNIT, mode), inside)
    wild = rng.standard_normal((1000, 2)) * 1e3
    moved = into_bounds(wild, UNIT, mode)
    assert np.all((moved >= UNIT.lower) & (moved <= UNIT.upper))


def test_zero_width_dimension_is_pinned() -> None:
    bounds = Bounds(lower=np.array([0.0, 2.0]), upper=np.array([1.0, 2.0]))
    moved = into_bounds(np.array([[0.5, 7.0], [0.5, -3.0]]), bounds, "reflect")
    assert moved[:, 1].tolist() == [2.0, 2.0]


def test_unknown_mode_is_an_error() -> None:
    with pytest.raises(ValueError, match="boundary mode"):
        into_bounds(np.zeros((1, 2)), UNIT, "wrap")  # type: ignore[arg-type]


def test_check_init() -> None:
    assert check_init(np.array([0.5, 0.0]), UNIT).tolist() == [0.5, 0.0]
    with pytest.raises(ValueError, match=r"\(2,\)"):
        check_init(np.zeros(3), UNIT)
    with pytest.raises(ValueError, match="finite"):
        check_init(np.array([np.nan, 0.0]), UNIT)
    with pytest.raises(ValueError, match="dimension 1"):
        check_init(np.array([0.5, 3.5]), UNIT)


def test_check_seed() -> None:
    assert check_seed(np.int64(3)) == 3
    for bad in (-1, 1.5, True, "0"):
        with pytest.raises(ValueError, match="seed"):
            check_seed(bad)  # type: ignore[arg-type]
