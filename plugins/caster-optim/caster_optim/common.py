"""Pieces the optimizers share: input checks, keeping samples in the box, run bookkeeping."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from caster_core.protocols import Problem
from caster_core.ranking import rank_order, ranks_ahead, total_violation
from caster_core.types import Bounds, OptHistory, OptResult
from caster_optim.specs import GaussianSearchConfig

BoundaryMode = Literal["reflect", "clip"]


def check_init(init: NDArray[np.float64], bounds: Bounds) -> NDArray[np.float64]:
    """``init`` as a fresh float64 ``(D,)`` array; ``ValueError`` unless it is finite, of the
    problem's dimension and inside the bounds."""
    x = np.array(init, dtype=np.float64, copy=True)
    if x.shape != (bounds.dimension,):
        raise ValueError(f"init must be ({bounds.dimension},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("init must be finite")
    if not bounds.contains(x):
        worst = int(np.argmax(np.maximum(bounds.lower - x, x - bounds.upper)))
        raise ValueError(
            f"init is outside the bounds (dimension {worst}: {float(x[worst])} not in "
            f"[{float(bounds.lower[worst])}, {float(bounds.upper[worst])}]); clip it before optimizing"
        )
    return x


def check_seed(seed: int) -> int:
    """``seed`` as an int >= 0 (what ``numpy.random.default_rng`` accepts)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return int(seed)


def into_bounds(x: NDArray[np.float64], bounds: Bounds, mode: BoundaryMode) -> NDArray[np.float64]:
    """Candidates ``(B, D)`` moved inside the box.

    ``reflect`` mirrors a coordinate at the face it crossed, repeatedly (a triangle wave of
    period twice the width), so every sample stays distinct and the density near a face has
    no spike; ``clip`` moves it onto the face. Coordinates already inside are returned bit for
    bit; dimensions of zero width become ``lower``. A final clip removes rounding overshoot, so
    the result is always inside.
    """
    lower, upper = bounds.lower, bounds.upper
    if mode == "reflect":
        width = upper - lower
        safe = np.where(width > 0, width, 1.0)
        y = np.mod(x - lower, 2.0 * safe)
        y = np.where(y > safe, 2.0 * safe - y, y)
        outside = (x < lower) | (x > upper)
        x = np.where(outside, np.where(width > 0, lower + y, lower), x)
    elif mode != "clip":
        raise ValueError(f"unknown boundary mode {mode!r}")
    return np.clip(x, lower, upper)


@dataclass
class RunLog:
    """Tracks the best candidate over a run (feasible-first) and the per-iteration history."""

    best: NDArray[np.float64] | None = None
    best_cost: float = np.inf
    best_violation: float = np.inf
    evaluations: int = 0
    _rows: list[tuple[float, float, float, float, int]] = field(default_factory=list)

    def record(
        self, candidates: NDArray[np.float64], costs: NDArray[np.float64], violations: NDArray[np.float64],
        new_evaluations: int,
    ) -> NDArray[np.intp]:
        """Log one generation ``(N, D)`` with costs ``(N,)`` and total violations ``(N,)``, of
        which ``new_evaluations`` were evaluated this iteration; returns its rank order."""
        order = rank_order(costs, violations)
        top = int(order[0])
        if self.best is None or ranks_ahead(costs[top], violations[top], self.best_cost, self.best_violation):
            self.best = candidates[top].copy()
            self.best_cost = float(costs[top])
            self.best_violation = float(violations[top])
        self.evaluations += int(new_evaluations)
        finite = costs[np.isfinite(costs)]
        mean_cost = float(finite.mean()) if finite.size else float("nan")
        feasible = float(np.mean(total_violation(costs, violations) == 0.0))
        self._rows.append((self.best_cost, self.best_violation, mean_cost, feasible, self.evaluations))
        return order

    def history(self) -> OptHistory:
        rows = self._rows
        return OptHistory(
            best_cost=np.array([r[0] for r in rows], dtype=np.float64),
            best_violation=np.array([r[1] for r in rows], dtype=np.float64),
            mean_cost=np.array([r[2] for r in rows], dtype=np.float64),
            feasible_fraction=np.array([r[3] for r in rows], dtype=np.float64),
            evaluations=np.array([r[4] for r in rows], dtype=np.int64),
        )

    def result(
        self, population: NDArray[np.float64], costs: NDArray[np.float64], violations: NDArray[np.float64],
        order: NDArray[np.intp],
    ) -> OptResult:
        """The result: the last generation sorted best first, the run's best, the history."""
        if self.best is None:
            raise RuntimeError("no generation was recorded")
        return OptResult(
            population=population[order],
            costs=costs[order],
            violations=violations[order],
            best=self.best,
            best_cost=self.best_cost,
            best_violation=self.best_violation,
            history=self.history(),
        )


@dataclass
class GaussianSearch:
    """The diagonal-Gaussian sampling distribution of a search (``mean``, ``std`` ``(D,)``),
    its random generator and its run log."""

    bounds: Bounds
    config: GaussianSearchConfig
    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    floor: NDArray[np.float64]
    rng: np.random.Generator
    log: RunLog

    @classmethod
    def start(cls, problem: Problem, init: NDArray[np.float64], seed: int, config: GaussianSearchConfig) -> GaussianSearch:
        """Checked ``init`` as the mean, ``init_std`` and ``min_std`` scaled by the bound width."""
        bounds = problem.bounds
        width = bounds.upper - bounds.lower
        return cls(
            bounds=bounds,
            config=config,
            mean=check_init(init, bounds),
            std=config.init_std * width,
            floor=config.min_std * width,
            rng=np.random.default_rng(check_seed(seed)),
            log=RunLog(),
        )

    def sample(self, count: int) -> NDArray[np.float64]:
        """``(count, D)`` candidates inside the box; the first is the mean itself."""
        x = self.mean + self.std * self.rng.standard_normal((count, self.bounds.dimension))
        x[0] = self.mean
        return into_bounds(x, self.bounds, self.config.boundary)

    def refit(self, mean: NDArray[np.float64], spread: NDArray[np.float64] | None) -> None:
        """Smooth towards the new ``mean`` (and ``spread``, when given), flooring the std."""
        a = self.config.momentum
        if spread is not None:
            self.std = np.maximum((1.0 - a) * spread + a * self.std, self.floor)
        self.mean = (1.0 - a) * mean + a * self.mean


def evaluate(problem: Problem, candidates: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Costs ``(B,)`` and total violations ``(B,)`` (``inf`` where the cost is not finite)."""
    evaluation = problem.evaluate(candidates)
    costs = np.asarray(evaluation.costs, dtype=np.float64)
    if costs.shape != (candidates.shape[0],):
        raise ValueError(f"the problem returned costs {costs.shape} for {candidates.shape[0]} candidates")
    return costs, total_violation(costs, evaluation.violations)
