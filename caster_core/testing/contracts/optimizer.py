"""Checks for Optimizers.

Every check builds the optimizer with the config the contract runs use (the plugin's defaults
unless its spec names a ``check_config``) and runs it on a problem from
:mod:`caster_core.testing.problems`. Nothing here changes a plugin's config: a plugin's
*default* settings must solve the known problems within :data:`SEARCH_BUDGET`.

What every optimizer must do:

- return a well-formed :class:`~caster_core.types.OptResult`: the population ``(N, D)`` with the
  costs ``(N,)`` and total violations ``(N,)`` the problem gives for it, a ``best`` ``(D,)``
  whose cost and violation are the problem's, and a non-empty history whose ``evaluations``
  count the candidates evaluated so far (cumulative) and whose last ``best_cost`` /
  ``best_violation`` are the result's;
- never evaluate or return a candidate outside the bounds;
- be bit-identical for the same problem, init and seed, also from a fresh instance;
- raise ``ValueError`` (or a caster error) naming ``init`` for an init of the wrong shape,
  non-finite, or outside the bounds.

With capability ``search``: solve the 24-D shifted quadratic and the boundary optimum within
:data:`SEARCH_BUDGET` evaluations and the problems' tolerances, and rank feasible-first (the
returned population sorted by :func:`caster_core.ranking.rank_order`, the best feasible whenever any
evaluated candidate was). With capability ``replay``: return the init unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from caster_core.plugin import Kind
from caster_core.ranking import rank_keys, rank_order
from caster_core.testing.contracts.base import (
    CheckContext,
    contract,
    expect_clear_error,
    require,
)
from caster_core.testing.problems import (
    KnownProblem,
    RecordingProblem,
    boundary_optimum,
    mostly_infeasible,
    pushes_against_bounds,
    shifted_quadratic,
)
from caster_core.types import OptResult

SEARCH_BUDGET = 5120
"""Most candidate evaluations a ``search`` optimizer may spend on one known problem with its
default config (for example population 64 x 80 iterations)."""

SEED = 0
"""The seed the checks pass to ``minimize``."""

_HISTORY_FIELDS = ("best_cost", "best_violation", "mean_cost", "feasible_fraction", "evaluations")


def _run(ctx: CheckContext, known: KnownProblem, seed: int = SEED) -> tuple[OptResult, RecordingProblem]:
    problem = RecordingProblem(known.problem)
    result = ctx.build().minimize(problem, known.init.copy(), seed)
    require(isinstance(result, OptResult), f"minimize must return an OptResult, got {type(result).__name__}")
    return result, problem


def _small_problem() -> KnownProblem:
    return boundary_optimum(dimension=3, seed=2)


@contract(Kind.OPTIMIZER)
def returns_well_formed_result(ctx: CheckContext) -> None:
    """The result has the right shapes, finite values the problem agrees with, and a history.

    Problem: ``boundary_optimum(dimension=3, seed=2)`` (a quadratic cut by a plane), seed 0.
    """
    known = _small_problem()
    result, problem = _run(ctx, known)
    D = known.dimension
    require(result.population.shape[1] == D, f"population must be (N, {D}), got {result.population.shape}")
    require(result.best.shape == (D,), f"best must be ({D},), got {result.best.shape}")
    for name in ("population", "costs", "violations", "best"):
        require(np.all(np.isfinite(getattr(result, name))), f"{name} has non-finite values on a finite problem")
    require(np.isfinite(result.best_cost) and np.isfinite(result.best_violation), "best_cost/best_violation must be finite")
    require(np.all(result.violations >= 0) and result.best_violation >= 0, "violations must be >= 0")

    again = known.problem.evaluate(result.population)
    require(np.allclose(result.costs, again.costs, rtol=1e-9, atol=1e-12),
            "costs are not the problem's costs of the returned population")
    require(np.allclose(result.violations, again.total_violation, rtol=1e-9, atol=1e-12),
            "violations are not the problem's total violations of the returned population")
    best = known.problem.evaluate(result.best[None, :])
    require(np.isclose(result.best_cost, best.costs[0], rtol=1e-9, atol=1e-12),
            f"best_cost {result.best_cost} is not the problem's cost of best ({best.costs[0]})")
    require(np.isclose(result.best_violation, best.total_violation[0], rtol=1e-9, atol=1e-12),
            f"best_violation {result.best_violation} is not the problem's ({best.total_violation[0]})")

    history = result.history
    require(history.num_iterations > 0, "history is empty")
    evaluations = history.evaluations
    require(bool(np.all(evaluations > 0) and np.all(np.diff(evaluations) >= 0)),
            f"history.evaluations must be positive and cumulative, got {evaluations.tolist()}")
    require(int(evaluations[-1]) == problem.evaluations,
            f"history says {int(evaluations[-1])} evaluations, the problem saw {problem.evaluations}")
    require(history.best_cost[-1] == result.best_cost and history.best_violation[-1] == result.best_violation,
            "the history's last best_cost/best_violation are not the result's")
    require(bool(np.all((history.feasible_fraction >= 0) & (history.feasible_fraction <= 1))),
            "history.feasible_fraction must lie in [0, 1]")


@contract(Kind.OPTIMIZER)
def stays_inside_bounds(ctx: CheckContext) -> None:
    """No candidate evaluated, no population member and no best lies outside the bounds.

    Problem: ``pushes_against_bounds(5)``: a linear cost falling away through asymmetric faces,
    the init 5 % of the width inside them. Every evaluated candidate is recorded.
    """
    known = pushes_against_bounds()
    result, problem = _run(ctx, known)
    bounds = known.problem.bounds
    seen = problem.candidates()
    require(seen.shape[0] > 0, "the optimizer evaluated nothing")
    outside = ~np.all((seen >= bounds.lower) & (seen <= bounds.upper), axis=1)
    require(not outside.any(), f"{int(outside.sum())} of {seen.shape[0]} evaluated candidates lie outside the bounds, "
            f"e.g. {seen[np.argmax(outside)].tolist()}")
    require(all(bounds.contains(x) for x in result.population), "a returned population member lies outside the bounds")
    require(bounds.contains(result.best), f"best lies outside the bounds: {result.best.tolist()}")


def _fields(result: OptResult) -> dict[str, Any]:
    out: dict[str, Any] = {name: getattr(result, name) for name in ("population", "costs", "violations", "best")}
    out["best_cost"] = np.array(result.best_cost)
    out["best_violation"] = np.array(result.best_violation)
    out.update({f"history.{name}": getattr(result.history, name) for name in _HISTORY_FIELDS})
    return out


@contract(Kind.OPTIMIZER)
def is_deterministic(ctx: CheckContext) -> None:
    """Same problem, init and seed give bit-identical results, from one instance or two.

    Problem: ``boundary_optimum(dimension=3, seed=2)``, seed 3, run three times.
    """
    known = _small_problem()
    optimizer = ctx.build()
    runs = [optimizer.minimize(known.problem, known.init.copy(), 3) for _ in range(2)]
    runs.append(ctx.build().minimize(known.problem, known.init.copy(), 3))
    first = _fields(runs[0])
    for label, run in (("a second run", runs[1]), ("a fresh instance", runs[2])):
        for name, value in _fields(run).items():
            require(np.array_equal(first[name], value, equal_nan=True),
                    f"{label} with the same seed changed {name}")


@contract(Kind.OPTIMIZER)
def rejects_bad_init(ctx: CheckContext) -> None:
    """An init of the wrong shape, with NaN, or outside the bounds raises ValueError (or a
    caster error) whose message mentions ``init``."""
    known = _small_problem()
    bounds = known.problem.bounds
    outside = known.init.copy()
    outside[1] = bounds.upper[1] + 0.5
    with_nan = known.init.copy()
    with_nan[0] = np.nan
    cases = {"of the wrong shape": np.zeros(known.dimension + 1), "with NaN": with_nan, "outside the bounds": outside}
    for what, init in cases.items():
        expect_clear_error(lambda init=init: ctx.build().minimize(known.problem, init, SEED), f"an init {what}", "init")


def _solves(ctx: CheckContext, known: KnownProblem) -> None:
    result, problem = _run(ctx, known)
    require(problem.evaluations <= SEARCH_BUDGET,
            f"used {problem.evaluations} evaluations, over the budget of {SEARCH_BUDGET}")
    assert known.x_star is not None
    distance = float(np.linalg.norm(result.best - known.x_star))
    require(result.best_violation <= known.violation_tolerance,
            f"best violates the constraints by {result.best_violation:.3g} (> {known.violation_tolerance})")
    require(distance <= known.x_tolerance,
            f"best is {distance:.4g} from the optimum (tolerance {known.x_tolerance}) after "
            f"{problem.evaluations} evaluations; cost {result.best_cost:.6g}, optimum {known.f_star}")


@contract(Kind.OPTIMIZER, requires={"search"})
def solves_shifted_quadratic(ctx: CheckContext) -> None:
    """Reaches the optimum of a 24-D shifted, ill-conditioned quadratic within budget.

    Problem: ``shifted_quadratic(24)``: box [-2, 2]^24, curvatures 1..10, optimum off-centre,
    init at the centre (~3.8 away). Budget: at most 5120 evaluations (e.g. population 64 x 80
    iterations) with the default config, seed 0. Pass: ``||best - x*|| <= 0.1``.
    """
    _solves(ctx, shifted_quadratic())


@contract(Kind.OPTIMIZER, requires={"search"})
def solves_boundary_optimum(ctx: CheckContext) -> None:
    """Reaches an optimum that lies on a constraint boundary, feasible, within budget.

    Problem: ``boundary_optimum(8)``: min ||x - c||^2 subject to a . x <= b cutting c off by 0.3;
    x* is the projection of c; init = c (infeasible). Budget: at most 5120 evaluations with the
    default config, seed 0. Pass: violation <= 1e-9 and ``||best - x*|| <= 0.06``.
    """
    _solves(ctx, boundary_optimum())


@contract(Kind.OPTIMIZER, requires={"search"})
def ranks_feasible_first(ctx: CheckContext) -> None:
    """Feasible candidates rank ahead: the population is sorted feasible-first and best is feasible.

    Problem: ``mostly_infeasible(6)``: feasible only in a small ball, the cost falling away from
    it, init outside. Pass: some evaluated candidate is feasible (within 5120 evaluations), the
    returned best is feasible and ranks no worse than any returned candidate, and the returned
    population is in :func:`caster_core.ranking.rank_order`.
    """
    known = mostly_infeasible()
    result, problem = _run(ctx, known)
    seen = problem.candidates()
    require(problem.evaluations <= SEARCH_BUDGET,
            f"used {problem.evaluations} evaluations, over the budget of {SEARCH_BUDGET}")
    require(bool(np.any(known.problem.evaluate(seen).feasible)),
            "no feasible candidate was ever evaluated: the search does not move towards feasibility")
    require(result.best_violation == 0.0, f"an evaluated candidate was feasible but best is not "
            f"(violation {result.best_violation:.3g}, cost {result.best_cost:.4g})")
    feasible = result.violations == 0.0
    if feasible.any():
        require(result.best_cost <= result.costs[feasible].min(),
                "a returned feasible candidate costs less than best")
    infeasible, value = rank_keys(result.costs, result.violations)
    order = rank_order(result.costs, result.violations)
    require(np.array_equal(infeasible[order], infeasible) and np.array_equal(value[order], value),
            f"the population is not sorted feasible-first: feasibility in the returned order is "
            f"{(~infeasible).astype(int).tolist()}")


@contract(Kind.OPTIMIZER, requires={"replay"})
def replay_returns_init(ctx: CheckContext) -> None:
    """best is the init, bit for bit, with the problem's cost and violation of it.

    Problem: ``boundary_optimum(8)`` with its infeasible init (a replay must not repair it).
    """
    known = boundary_optimum()
    result, _ = _run(ctx, known)
    require(np.array_equal(result.best, known.init), "best is not the init")
    expected = known.problem.evaluate(known.init[None, :])
    require(result.best_cost == expected.costs[0] and result.best_violation == expected.total_violation[0],
            f"best_cost/best_violation ({result.best_cost}, {result.best_violation}) are not the init's "
            f"({expected.costs[0]}, {expected.total_violation[0]})")


__all__ = [
    "SEARCH_BUDGET",
    "SEED",
    "returns_well_formed_result",
    "stays_inside_bounds",
    "is_deterministic",
    "rejects_bad_init",
    "solves_shifted_quadratic",
    "solves_boundary_optimum",
    "ranks_feasible_first",
    "replay_returns_init",
]
