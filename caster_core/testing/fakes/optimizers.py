"""Fake optimizers for tests only.

:class:`FakeRandomSearch` is a tiny honest local random search that passes every optimizer
check, ``search`` ones included; :class:`FakeReplay` is an honest replay. Each ``BrokenFake*``
breaks exactly one check of the optimizer contract and is meant to fail that check and no
other (``tests/testing/test_optimizer_contracts.py`` proves it). Each has a
:class:`~caster_core.plugin.PluginSpec`; :data:`BROKEN` pairs each spec with the check it breaks.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.protocols import Problem
from caster_core.ranking import rank_order
from caster_core.specs import EmptyConfig, PluginConfig
from caster_core.types import Bounds, OptHistory, OptResult

__all__ = [
    "FakeRandomSearchConfig",
    "FakeRandomSearch",
    "FakeReplay",
    "FAKE_RANDOM_SEARCH",
    "FAKE_REPLAY",
    "BROKEN",
]


def _checked_init(init: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
    x = np.array(init, dtype=np.float64, copy=True)
    if x.shape != (bounds.dimension,) or not np.all(np.isfinite(x)) or not bounds.contains(x):
        raise ValueError(f"init must be finite, ({bounds.dimension},) and inside the bounds")
    return x


def _ahead(cost_a: float, violation_a: float, cost_b: float, violation_b: float) -> bool:
    """Whether candidate a ranks strictly ahead of b (feasible first, then cost / violation)."""
    key_a = (violation_a != 0.0, violation_a if violation_a != 0.0 else cost_a)
    key_b = (violation_b != 0.0, violation_b if violation_b != 0.0 else cost_b)
    return key_a < key_b


class FakeRandomSearchConfig(PluginConfig):
    population: int = Field(default=64, ge=2, description="Candidates drawn per iteration around the incumbent.")
    iterations: int = Field(default=75, ge=1, description="Iterations to run.")
    step: float = Field(default=0.25, gt=0, description="Initial sampling std as a fraction of the bound width.")
    shrink: float = Field(default=0.7, gt=0, le=1, description="Step factor after an iteration that found nothing better.")


class FakeRandomSearch:
    """(1 + population) random local search, feasible-first.

    Iteration 0 evaluates the init; each iteration then draws ``population`` Gaussian samples
    around the incumbent (std ``step * width``), clips them into the box, and moves to the best
    if it ranks ahead of the incumbent; otherwise the step shrinks by ``shrink``. The result's
    population is the last batch sorted feasible-first; history ``evaluations`` is cumulative.
    The ``_`` methods are the seams the broken fakes override.
    """

    def __init__(self, config: FakeRandomSearchConfig) -> None:
        self.config = config

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        bounds = problem.bounds
        best = self._check_init(init, bounds)
        rng = self._rng(seed)
        width = bounds.upper - bounds.lower
        step = self.config.step
        x = best[None, :]
        c, v = self._evaluate(problem, x)
        best_c, best_v = float(c[0]), float(v[0])
        rows = [(best_c, best_v, float(c[0]), float(v[0] == 0.0), 1)]
        seen_infeasible = bool(v[0] > 0)
        for _ in range(self.config.iterations):
            if self._stop(seen_infeasible, best_v):
                break
            noise = rng.standard_normal((self.config.population, bounds.dimension)) * self._mask(bounds.dimension)
            x = self._into_bounds(best + step * width * noise, bounds)
            c, v = self._evaluate(problem, x)
            seen_infeasible |= bool(np.any(v > 0))
            top = int(rank_order(c, v)[0])
            if _ahead(float(c[top]), float(v[top]), best_c, best_v):
                best, best_c, best_v = x[top].copy(), float(c[top]), float(v[top])
            else:
                step *= self.config.shrink
            finite = c[np.isfinite(c)]
            rows.append((best_c, best_v, float(finite.mean()) if finite.size else float("nan"),
                         float(np.mean(v == 0.0)), rows[-1][4] + x.shape[0]))
        order = self._order(c, v)
        return OptResult(x[order], c[order], v[order], best, best_c, best_v, self._history(rows))

    # -- seams -------------------------------------------------------------------------------

    def _check_init(self, init: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        return _checked_init(init, bounds)

    def _rng(self, seed: int) -> np.random.Generator:
        return np.random.default_rng(seed)

    def _mask(self, dimension: int) -> NDArray[np.float64]:
        return np.ones(dimension)

    def _into_bounds(self, x: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        return bounds.clip(x)

    def _stop(self, seen_infeasible: bool, best_violation: float) -> bool:
        return False

    def _order(self, costs: NDArray[np.float64], violations: NDArray[np.float64]) -> NDArray[np.intp]:
        return rank_order(costs, violations)

    def _history(self, rows: list[tuple[float, float, float, float, int]]) -> OptHistory:
        columns = list(zip(*rows))
        return OptHistory(*(np.array(col) for col in columns))

    @staticmethod
    def _evaluate(problem: Problem, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        evaluation = problem.evaluate(x)
        return np.asarray(evaluation.costs, dtype=np.float64), evaluation.total_violation


class FakeReplay:
    """Honest replay: evaluates the init once and returns it as best."""

    def __init__(self, config: EmptyConfig) -> None:
        self.config = config

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        x = _checked_init(init, problem.bounds)[None, :]
        x = self._moved(x, problem.bounds)
        evaluation = problem.evaluate(x)
        c, v = float(evaluation.costs[0]), float(evaluation.total_violation[0])
        history = OptHistory(np.array([c]), np.array([v]), np.array([c]), np.array([float(v == 0.0)]), np.array([1]))
        return OptResult(x, np.array([c]), np.array([v]), x[0], c, v, history)

    def _moved(self, x: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        return x


# -- broken fakes: each overrides one seam ----------------------------------------------------


class BrokenFakeOutOfBounds(FakeRandomSearch):
    """Never moves samples into the box: evaluates candidates outside the bounds."""

    def _into_bounds(self, x: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        return x


class BrokenFakeNondeterministic(FakeRandomSearch):
    """Adds unseeded jitter (1e-9 of the bound width) to every candidate.

    The search itself stays seeded, so it solves as well as the honest fake and fails only the
    determinism check, never a quality check by bad luck.
    """

    def _into_bounds(self, x: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        jitter = np.random.default_rng().uniform(-1e-9, 1e-9, x.shape) * (bounds.upper - bounds.lower)
        return bounds.clip(x + jitter)


class BrokenFakeAcceptsBadInit(FakeRandomSearch):
    """Silently clips whatever init it gets instead of rejecting a bad one."""

    def _check_init(self, init: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        x = np.asarray(init, dtype=np.float64)
        return bounds.clip(np.resize(np.nan_to_num(x), bounds.dimension))


class BrokenFakeEmptyHistory(FakeRandomSearch):
    """Returns an empty history."""

    def _history(self, rows: list[tuple[float, float, float, float, int]]) -> OptHistory:
        empty = np.zeros(0)
        return OptHistory(empty, empty, empty, empty, np.zeros(0, dtype=np.int64))


class BrokenFakeSubspace(FakeRandomSearch):
    """Only ever moves the first 8 coordinates (a bug in building the noise)."""

    def _mask(self, dimension: int) -> NDArray[np.float64]:
        return (np.arange(dimension) < 8).astype(np.float64)


class BrokenFakeStopsWhenFeasible(FakeRandomSearch):
    """Stops as soon as it holds a feasible point once it has seen an infeasible one (mistakes
    reaching feasibility for convergence), so it never walks to a boundary optimum."""

    def _stop(self, seen_infeasible: bool, best_violation: float) -> bool:
        return seen_infeasible and best_violation == 0.0


class BrokenFakeUnsortedPopulation(FakeRandomSearch):
    """Returns the last batch in sampling order, infeasible candidates mixed in ahead."""

    def _order(self, costs: NDArray[np.float64], violations: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.arange(costs.shape[0])


class BrokenFakeReplayMoves(FakeReplay):
    """A 'replay' that nudges the init 1 % of the way towards the box centre."""

    def _moved(self, x: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
        return x + 0.01 * (0.5 * (bounds.lower + bounds.upper) - x)


def _spec(name: str, factory: type, capabilities: set[str], summary: str,
          config: type[PluginConfig] = FakeRandomSearchConfig) -> PluginSpec:
    return PluginSpec(kind=Kind.OPTIMIZER, name=name, factory=factory, config=config,
                      capabilities=frozenset(capabilities), summary=summary)


FAKE_RANDOM_SEARCH = _spec("fake_random_search", FakeRandomSearch, {"search"}, "Fake: honest local random search.")
FAKE_REPLAY = _spec("fake_replay", FakeReplay, {"replay"}, "Fake: honest replay of the init.", EmptyConfig)

BROKEN: tuple[tuple[PluginSpec, str], ...] = (
    (_spec("broken_fake_out_of_bounds", BrokenFakeOutOfBounds, {"search"}, "Broken fake: leaves the box."),
     "optimizer.stays_inside_bounds"),
    (_spec("broken_fake_nondeterministic", BrokenFakeNondeterministic, {"search"}, "Broken fake: unseeded jitter on every candidate."),
     "optimizer.is_deterministic"),
    (_spec("broken_fake_accepts_bad_init", BrokenFakeAcceptsBadInit, {"search"}, "Broken fake: clips a bad init."),
     "optimizer.rejects_bad_init"),
    (_spec("broken_fake_empty_history", BrokenFakeEmptyHistory, {"search"}, "Broken fake: empty history."),
     "optimizer.returns_well_formed_result"),
    (_spec("broken_fake_subspace", BrokenFakeSubspace, {"search"}, "Broken fake: searches 8 coordinates only."),
     "optimizer.solves_shifted_quadratic"),
    (_spec("broken_fake_stops_when_feasible", BrokenFakeStopsWhenFeasible, {"search"}, "Broken fake: stops at feasibility."),
     "optimizer.solves_boundary_optimum"),
    (_spec("broken_fake_unsorted_population", BrokenFakeUnsortedPopulation, {"search"}, "Broken fake: unsorted population."),
     "optimizer.ranks_feasible_first"),
    (_spec("broken_fake_replay_moves", BrokenFakeReplayMoves, {"replay"}, "Broken fake: replay that moves the init.", EmptyConfig),
     "optimizer.replay_returns_init"),
)
"""Each broken fake's spec and the one check it must fail."""
