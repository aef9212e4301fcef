"""Feasible-first ranking."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.ranking import feasible_mask, rank_order, ranks_ahead, total_violation


def test_any_feasible_ranks_ahead_of_every_infeasible() -> None:
    costs = np.array([100.0, -5.0, 50.0, -10.0])
    violations = np.array([0.0, 0.1, 0.0, 1e-12])
    assert rank_order(costs, violations).tolist() == [2, 0, 3, 1]


def test_feasible_by_cost_infeasible_by_violation() -> None:
    costs = np.array([3.0, 0.0, 1.0, 9.0, 2.0])
    violations = np.array([0.0, 0.5, 0.0, 0.2, 0.0])
    assert rank_order(costs, violations).tolist() == [2, 4, 0, 3, 1]


def test_non_finite_costs_are_infeasible_behind_finite_violations() -> None:
    costs = np.array([np.nan, 1.0, -np.inf, 2.0, np.inf])
    violations = np.array([0.0, 3.0, 0.0, 0.0, 0.0])
    assert total_violation(costs, violations).tolist() == [np.inf, 3.0, np.inf, 0.0, np.inf]
    assert feasible_mask(costs, violations).tolist() == [False, False, False, True, False]
    assert rank_order(costs, violations).tolist() == [3, 1, 0, 2, 4]


def test_violation_columns_are_summed() -> None:
    costs = np.zeros(3)
    violations = np.array([[0.1, 0.1], [0.0, 0.15], [0.0, 0.0]])
    assert np.allclose(total_violation(costs, violations), [0.2, 0.15, 0.0])
    assert rank_order(costs, violations).tolist() == [2, 1, 0]


def test_ties_keep_input_order() -> None:
    assert rank_order(np.ones(5), np.zeros(5)).tolist() == [0, 1, 2, 3, 4]
    assert rank_order(np.arange(4.0), np.full(4, 0.3)).tolist() == [0, 1, 2, 3]


def test_ranks_ahead() -> None:
    assert ranks_ahead(10.0, 0.0, -10.0, 0.01)
    assert not ranks_ahead(-10.0, 0.01, 10.0, 0.0)
    assert ranks_ahead(1.0, 0.0, 2.0, 0.0)
    assert ranks_ahead(9.0, 0.1, 0.0, 0.2)
    assert not ranks_ahead(1.0, 0.0, 1.0, 0.0)
    assert ranks_ahead(1.0, 5.0, np.nan, 0.0)


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="violations"):
        rank_order(np.zeros(3), np.zeros(4))
