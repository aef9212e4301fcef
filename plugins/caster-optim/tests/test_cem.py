"""The cross-entropy method: its update rule, bounds, bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.errors import ConfigError
from caster_core.problem import FunctionProblem
from caster_core.testing.problems import RecordingProblem, pushes_against_bounds
from caster_core.types import Bounds
from caster_optim.cem import CrossEntropyOptimizer
from caster_optim.specs import CEM, CEMConfig

GRADIENT = np.array([1.0, -2.0, 0.5, 3.0])
WIDE = Bounds(lower=np.full(4, -100.0), upper=np.full(4, 100.0))  # no sample reaches a face


def linear() -> RecordingProblem:
    return RecordingProblem(FunctionProblem(WIDE, cost=lambda x: x @ GRADIENT))


def test_first_batch_is_init_plus_seeded_noise_and_update_follows_the_rule() -> None:
    config = CEMConfig(population=16, elite_fraction=0.25, iterations=2, init_std=0.01, momentum=0.4, min_std=0.0)
    problem = linear()
    init = np.array([1.0, -2.0, 3.0, 0.5])
    CrossEntropyOptimizer(config).minimize(problem, init, seed=5)

    rng = np.random.default_rng(5)
    std1 = 0.01 * 200.0 * np.ones(4)
    first = init + std1 * rng.standard_normal((16, 4))
    first[0] = init
    assert np.array_equal(problem.batches[0], first)  # init evaluated as is, noise from default_rng(seed)

    elites = first[np.argsort(first @ GRADIENT)[:4]]
    mean2 = 0.6 * elites.mean(axis=0) + 0.4 * init
    std2 = 0.6 * np.sqrt(np.mean((elites - init) ** 2, axis=0)) + 0.4 * std1
    second = mean2 + std2 * rng.standard_normal((16, 4))
    second[0] = mean2
    assert np.allclose(problem.batches[1], second, rtol=0, atol=1e-12)


def test_min_std_floor_holds() -> None:
    config = CEMConfig(population=16, elite_fraction=0.25, iterations=2, init_std=0.01, momentum=0.0, min_std=0.05)
    problem = linear()
    CrossEntropyOptimizer(config).minimize(problem, np.zeros(4), seed=1)
    rng = np.random.default_rng(1)
    rng.standard_normal((16, 4))
    z = rng.standard_normal((16, 4))
    second = problem.batches[1]
    # the refitted std (about 2) is below the floor 0.05 * 200 = 10, so the floor is used
    assert np.allclose((second[1:] - second[0]) / z[1:], 10.0)


def test_std_collapses_without_floor_but_not_with_it() -> None:
    bounds = Bounds(lower=-np.ones(3), upper=np.ones(3))
    bowl = FunctionProblem(bounds, cost=lambda x: np.sum((x - 0.2) ** 2, axis=1))
    spreads = {}
    for floor in (0.0, 0.01):
        problem = RecordingProblem(bowl)
        CEM.create({"iterations": 60, "min_std": floor}).minimize(problem, np.zeros(3), seed=0)
        last = problem.batches[-1]
        spreads[floor] = float(np.std(last[1:] - last[0]))
    assert spreads[0.0] < 1e-4
    assert 0.01 < spreads[0.01] < 0.04  # about the floor 0.01 * width 2


def test_optimum_at_init_is_returned_exactly() -> None:
    init = np.array([0.3, -0.7, 0.1])
    bowl = FunctionProblem(Bounds(-np.ones(3), np.ones(3)), cost=lambda x: np.sum((x - init) ** 2, axis=1))
    result = CEM.create().minimize(bowl, init, seed=0)
    assert np.array_equal(result.best, init)
    assert result.best_cost == 0.0


@pytest.mark.parametrize("keep", [0, 3])
def test_history_has_one_row_per_iteration(keep: int) -> None:
    problem = linear()
    result = CEM.create({"population": 10, "iterations": 7, "keep_elites": keep}).minimize(problem, np.zeros(4), seed=0)
    assert result.history.num_iterations == 7
    expected = 10 + np.arange(7) * (10 - keep)
    assert result.history.evaluations.tolist() == expected.tolist()
    assert [b.shape[0] for b in problem.batches] == [10] + [10 - keep] * 6
    assert result.population.shape == (10, 4)
    assert np.all(np.diff(result.history.best_cost) <= 0)


def test_kept_elites_join_the_next_generation() -> None:
    problem = linear()
    optimizer = CEM.create({"population": 10, "iterations": 2, "keep_elites": 2, "momentum": 0.0})
    result = optimizer.minimize(problem, np.zeros(4), seed=2)
    first = problem.batches[0]
    best_two = first[np.argsort(first @ GRADIENT)[:2]]
    for row in best_two:
        assert any(np.array_equal(row, member) for member in result.population)


def test_keep_elites_must_leave_room_for_new_samples() -> None:
    with pytest.raises(ConfigError, match="keep_elites"):
        CEM.validate_config({"population": 8, "keep_elites": 8})


@pytest.mark.parametrize("mode", ["reflect", "clip"])
def test_samples_stay_in_the_box(mode: str) -> None:
    known = pushes_against_bounds()
    problem = RecordingProblem(known.problem)
    result = CEM.create({"boundary": mode}).minimize(problem, known.init, seed=0)
    seen = problem.candidates()
    lower, upper = known.problem.bounds.lower, known.problem.bounds.upper
    assert np.all((seen >= lower) & (seen <= upper))
    on_face = np.any((seen == lower) | (seen == upper), axis=1).mean()
    if mode == "clip":
        assert on_face > 0.5  # clipping piles samples onto the faces the cost pushes against
    else:
        assert on_face == 0.0  # reflected samples stay distinct from the faces
    assert np.linalg.norm(result.best - known.x_star) < 0.05


def test_nan_costs_are_never_chosen() -> None:
    bounds = Bounds(-np.ones(2), np.ones(2))
    # cheaper to the right, but NaN (a diverged rollout, say) for x0 > 0.25
    problem = FunctionProblem(bounds, cost=lambda x: np.where(x[:, 0] > 0.25, np.nan, -x[:, 0]))
    result = CEM.create({"iterations": 15}).minimize(problem, np.array([-0.5, 0.0]), seed=0)
    assert np.isfinite(result.best_cost) and result.best_violation == 0.0
    assert 0.2 < result.best[0] <= 0.25
    assert np.isinf(result.violations[~np.isfinite(result.costs)]).all()


def test_zero_width_dimension_stays_fixed() -> None:
    bounds = Bounds(lower=np.array([-1.0, 0.4]), upper=np.array([1.0, 0.4]))
    problem = RecordingProblem(FunctionProblem(bounds, cost=lambda x: x[:, 0] ** 2))
    CEM.create({"iterations": 3}).minimize(problem, np.array([0.5, 0.4]), seed=0)
    assert np.all(problem.candidates()[:, 1] == 0.4)


def test_different_seeds_differ() -> None:
    a = CEM.create().minimize(linear(), np.zeros(4), seed=0)
    b = CEM.create().minimize(linear(), np.zeros(4), seed=1)
    assert not np.array_equal(a.population, b.population)
