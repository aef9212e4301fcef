"""The optimizer contract tests itself: honest fakes pass, each broken fake fails exactly its check."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.plugin import Kind
from caster_core.problem import FunctionProblem
from caster_core.ranking import rank_order
from caster_core.testing import check_plugin, checks_for
from caster_core.testing.fakes.optimizers import BROKEN, FAKE_RANDOM_SEARCH, FAKE_REPLAY
from caster_core.testing.problems import (
    RecordingProblem,
    boundary_optimum,
    mostly_infeasible,
    pushes_against_bounds,
    shifted_quadratic,
)
from caster_core.types import Bounds


def _optimizer_checks(spec) -> set[str]:
    return {c.name for c in checks_for(spec) if c.kind == Kind.OPTIMIZER}


def test_every_optimizer_check_has_a_broken_fake() -> None:
    all_checks = _optimizer_checks(FAKE_RANDOM_SEARCH) | _optimizer_checks(FAKE_REPLAY)
    assert all_checks == {check for _, check in BROKEN}
    assert len({spec.name for spec, _ in BROKEN}) == len(BROKEN)


@pytest.mark.parametrize("spec", [FAKE_RANDOM_SEARCH, FAKE_REPLAY], ids=lambda s: s.name)
def test_honest_fakes_pass_every_check(spec) -> None:
    report = check_plugin(spec)
    names = {r.check for r in report.results}
    assert _optimizer_checks(spec) <= names
    assert report.passed, [(r.check, r.message) for r in report.failed]


@pytest.mark.parametrize(("spec", "check"), BROKEN, ids=[spec.name for spec, _ in BROKEN])
def test_broken_fake_fails_exactly_its_check(spec, check) -> None:
    report = check_plugin(spec)
    assert check in {r.check for r in report.results}, f"{check} did not run for {spec.name}"
    failed = {r.check for r in report.failed}
    assert failed == {check}, [(r.check, r.message) for r in report.failed]


def test_search_checks_skip_a_plugin_without_the_capability() -> None:
    names = _optimizer_checks(FAKE_REPLAY)
    assert "optimizer.replay_returns_init" in names
    assert not names & {"optimizer.solves_shifted_quadratic", "optimizer.solves_boundary_optimum",
                        "optimizer.ranks_feasible_first"}
    assert "optimizer.replay_returns_init" not in _optimizer_checks(FAKE_RANDOM_SEARCH)


def test_feasible_first_order() -> None:
    costs = np.array([5.0, 1.0, np.nan, 0.5, 3.0, 2.0])
    violations = np.array([0.0, 0.2, 0.0, 0.0, 0.1, 0.0])
    # feasible 3 (0.5), 5 (2.0), 0 (5.0); infeasible 4 (0.1), 1 (0.2), then NaN cost 2 (inf)
    assert rank_order(costs, violations).tolist() == [3, 5, 0, 4, 1, 2]


def test_known_problems_have_the_stated_optima() -> None:
    quadratic = shifted_quadratic()
    assert quadratic.dimension == 24
    at_star = quadratic.problem.evaluate(quadratic.x_star[None, :])
    assert at_star.costs[0] == pytest.approx(quadratic.f_star)
    near = quadratic.x_star + 1e-3 * np.eye(24)
    assert np.all(quadratic.problem.evaluate(near).costs > quadratic.f_star)
    assert quadratic.problem.bounds.contains(quadratic.x_star)
    assert np.linalg.norm(quadratic.init - quadratic.x_star) > 3.0

    boundary = boundary_optimum()
    star = boundary.problem.evaluate(boundary.x_star[None, :])
    assert star.costs[0] == pytest.approx(boundary.f_star)
    assert star.total_violation[0] <= 1e-12
    assert boundary.problem.evaluate(boundary.init[None, :]).total_violation[0] > 0
    # x* is the best feasible point: random feasible points nearby all cost more
    rng = np.random.default_rng(0)
    around = boundary.x_star + 0.05 * rng.standard_normal((2000, boundary.dimension))
    evaluation = boundary.problem.evaluate(around)
    assert evaluation.feasible.any()
    assert np.all(evaluation.costs[evaluation.feasible] >= boundary.f_star - 1e-9)

    sparse = mostly_infeasible()
    box = rng.uniform(-1.0, 1.0, size=(20000, sparse.dimension))
    assert sparse.problem.evaluate(box).feasible.mean() < 0.01
    assert sparse.problem.evaluate(sparse.init[None, :]).total_violation[0] > 0

    corner = pushes_against_bounds()
    assert corner.problem.bounds.contains(corner.init) and corner.problem.bounds.contains(corner.x_star)
    shifted = corner.x_star + 0.01 * (corner.init - corner.x_star)
    assert corner.problem.evaluate(shifted[None, :]).costs[0] > corner.f_star


def test_function_problem_checks_shapes_and_records() -> None:
    bounds = Bounds(lower=-np.ones(2), upper=np.ones(2))
    problem = FunctionProblem(bounds, cost=lambda x: x.sum(axis=1), constraints=lambda x: np.maximum(x, 0.0))
    evaluation = problem.evaluate(np.array([[0.5, -0.5], [-1.0, -1.0]]))
    assert evaluation.costs.tolist() == [0.0, -2.0]
    assert evaluation.violations.tolist() == [[0.5, 0.0], [0.0, 0.0]]
    assert evaluation.feasible.tolist() == [False, True]
    with pytest.raises(ValueError, match=r"\(B, 2\)"):
        problem.evaluate(np.zeros(2))
    bad_cost = FunctionProblem(bounds, cost=lambda x: x)
    with pytest.raises(ValueError, match="cost must return"):
        bad_cost.evaluate(np.zeros((3, 2)))
    unconstrained = FunctionProblem(bounds, cost=lambda x: x[:, 0])
    assert unconstrained.evaluate(np.zeros((4, 2))).violations.shape == (4, 0)

    recording = RecordingProblem(problem)
    recording.evaluate(np.zeros((3, 2)))
    recording.evaluate(np.ones((2, 2)))
    assert recording.evaluations == 5
    assert recording.candidates().shape == (5, 2)


def test_function_problem_hands_the_cost_a_read_only_copy() -> None:
    def cost(x):
        x[0, 0] = 99.0  # must not reach the caller's array
        return x.sum(axis=1)

    problem = FunctionProblem(Bounds(lower=np.zeros(1), upper=np.ones(1)), cost=cost)
    candidates = np.zeros((1, 1))
    with pytest.raises(ValueError, match="read-only"):
        problem.evaluate(candidates)
    assert candidates[0, 0] == 0.0
