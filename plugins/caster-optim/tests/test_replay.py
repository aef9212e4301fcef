"""The replay optimizer."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.testing.problems import RecordingProblem, boundary_optimum
from caster_optim.specs import REPLAY


def test_returns_the_init_evaluated_once() -> None:
    known = boundary_optimum()
    problem = RecordingProblem(known.problem)
    result = REPLAY.create().minimize(problem, known.init, seed=11)
    assert problem.evaluations == 1
    assert np.array_equal(result.population, known.init[None, :])
    assert np.array_equal(result.best, known.init)
    assert result.best_violation > 0  # infeasible, and returned as is
    assert result.history.num_iterations == 1 and result.history.evaluations.tolist() == [1]


def test_rejects_an_init_outside_the_bounds() -> None:
    known = boundary_optimum()
    with pytest.raises(ValueError, match="outside the bounds"):
        REPLAY.create().minimize(known.problem, np.full(known.dimension, 2.0), seed=0)
