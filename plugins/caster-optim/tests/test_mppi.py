"""The path-integral optimizer: its weights, its update rule, bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.problem import FunctionProblem
from caster_core.testing.problems import RecordingProblem, mostly_infeasible
from caster_core.types import Bounds
from caster_optim.mppi import MPPIOptimizer, path_integral_weights
from caster_optim.specs import MPPI, MPPIConfig

GRADIENT = np.array([1.0, -2.0, 0.5])
WIDE = Bounds(lower=np.full(3, -100.0), upper=np.full(3, 100.0))


def linear() -> RecordingProblem:
    return RecordingProblem(FunctionProblem(WIDE, cost=lambda x: x @ GRADIENT))


def test_weights_follow_the_normalised_softmax() -> None:
    costs = np.array([3.0, 1.0, 2.0, 5.0])
    w = path_integral_weights(costs, np.zeros(4), temperature=0.5)
    s = (costs - 1.0) / 4.0  # range of the batch is 4
    expected = np.exp(-s / 0.5) / np.exp(-s / 0.5).sum()
    assert np.allclose(w, expected)
    # the temperature is relative to the batch's range: scaling the costs changes nothing
    assert np.allclose(path_integral_weights(1000.0 * costs, np.zeros(4), 0.5), w)
    sharper = path_integral_weights(costs, np.zeros(4), temperature=0.05)
    assert sharper[1] > w[1] and np.isclose(sharper.sum(), 1.0)


def test_infeasible_candidates_get_no_weight_while_any_is_feasible() -> None:
    costs = np.array([10.0, -50.0, 20.0, np.nan])
    violations = np.array([0.0, 0.01, 0.0, 0.0])
    w = path_integral_weights(costs, violations, temperature=0.1)
    assert w[1] == 0.0 and w[3] == 0.0
    assert w[0] > w[2] > 0.0 and np.isclose(w.sum(), 1.0)


def test_without_feasible_candidates_weights_follow_the_violation() -> None:
    w = path_integral_weights(np.array([0.0, -9.0, 4.0]), np.array([0.3, 0.9, 0.1]), temperature=0.1)
    assert w[2] > w[0] > w[1]
    assert path_integral_weights(np.array([np.nan, np.nan]), np.zeros(2), 0.1) is None


def test_equal_costs_give_equal_weights() -> None:
    assert np.allclose(path_integral_weights(np.ones(4), np.zeros(4), 0.1), 0.25)


@pytest.mark.parametrize("update_std", [True, False])
def test_update_follows_the_rule(update_std: bool) -> None:
    config = MPPIConfig(population=12, iterations=2, temperature=0.2, init_std=0.01, momentum=0.3,
                        min_std=0.0, update_std=update_std)
    problem = linear()
    init = np.array([2.0, -1.0, 0.5])
    MPPIOptimizer(config).minimize(problem, init, seed=4)

    rng = np.random.default_rng(4)
    std1 = np.full(3, 0.01 * 200.0)
    first = init + std1 * rng.standard_normal((12, 3))
    first[0] = init
    assert np.array_equal(problem.batches[0], first)

    w = path_integral_weights(first @ GRADIENT, np.zeros(12), 0.2)
    mean2 = 0.7 * (w @ first) + 0.3 * init
    std2 = 0.7 * np.sqrt(w @ (first - init) ** 2) + 0.3 * std1 if update_std else std1
    second = mean2 + std2 * rng.standard_normal((12, 3))
    second[0] = mean2
    assert np.allclose(problem.batches[1], second, rtol=0, atol=1e-12)


def test_min_std_floor_holds() -> None:
    bounds = Bounds(lower=-np.ones(3), upper=np.ones(3))
    bowl = FunctionProblem(bounds, cost=lambda x: np.sum((x - 0.2) ** 2, axis=1))
    spreads = {}
    for floor in (0.0, 0.01):
        problem = RecordingProblem(bowl)
        MPPI.create({"iterations": 80, "min_std": floor}).minimize(problem, np.zeros(3), seed=0)
        last = problem.batches[-1]
        spreads[floor] = float(np.std(last[1:] - last[0]))
    assert spreads[0.0] < 2e-3
    assert 0.01 < spreads[0.01] < 0.04


def test_history_has_one_row_per_iteration() -> None:
    result = MPPI.create({"population": 9, "iterations": 6}).minimize(linear(), np.zeros(3), seed=0)
    assert result.history.num_iterations == 6
    assert result.history.evaluations.tolist() == [9, 18, 27, 36, 45, 54]
    assert result.population.shape == (9, 3)


def test_optimum_at_init_is_returned_exactly() -> None:
    init = np.array([0.3, -0.7, 0.1])
    bowl = FunctionProblem(Bounds(-np.ones(3), np.ones(3)), cost=lambda x: np.sum((x - init) ** 2, axis=1))
    result = MPPI.create().minimize(bowl, init, seed=0)
    assert np.array_equal(result.best, init)


def test_finds_feasibility_from_outside() -> None:
    known = mostly_infeasible()
    result = MPPI.create().minimize(known.problem, known.init, seed=3)
    assert result.best_violation == 0.0
    assert result.history.feasible_fraction[0] < result.history.feasible_fraction[-1]
