"""Model-predictive path integral (MPPI) style search over a box-bounded vector."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.protocols import Problem
from caster_core.ranking import total_violation
from caster_core.types import OptResult
from caster_optim.common import GaussianSearch, evaluate
from caster_optim.specs import MPPIConfig


def path_integral_weights(
    costs: NDArray[np.float64], violations: NDArray[np.float64], temperature: float
) -> NDArray[np.float64] | None:
    """Softmax weights ``(B,)`` over the ranking-adjusted cost, or ``None`` when no candidate
    carries information (every cost or violation is non-finite). Costs ``(B,)``, violations
    ``(B,)`` total or ``(B, C)``; a non-finite cost counts as an infinite violation.

    The ranking-adjusted cost ``s`` maps feasible-first ranking onto one number:

    - if any candidate is feasible, ``s = cost`` for feasible candidates and ``s = +inf``
      (weight 0) for infeasible ones, so every feasible candidate outweighs every infeasible
      one;
    - if none is, ``s = total violation``, so the mean moves towards feasibility.

    Then ``w = softmax(-(s - min s) / (temperature * range))`` where ``range`` is
    ``max s - min s`` over the finite ``s`` of the batch (1 when that is 0): the temperature is
    a fraction of the batch's spread, so the same setting works whatever the cost's unit.
    """
    c = np.asarray(costs, dtype=np.float64)
    v = total_violation(c, violations)
    feasible = v == 0.0
    if feasible.any():
        s = np.where(feasible, c, np.inf)
    else:
        s = v
    finite = np.isfinite(s)
    if not finite.any():
        return None
    low, high = s[finite].min(), s[finite].max()
    spread = high - low if high > low else 1.0
    logits = np.where(finite, -(s - low) / (temperature * spread), -np.inf)
    w = np.exp(logits - logits[finite].max())
    return w / w.sum()


class MPPIOptimizer:
    """Path-integral search: a weighted-mean update of a diagonal Gaussian.

    Per iteration: draw ``population`` samples around ``mean`` with per-dimension ``std``
    (sample 0 is the mean itself, so iteration 0 evaluates ``init``), move them into the box
    (``config.boundary``), evaluate, and weight them with :func:`path_integral_weights`. Then
    ``mean = (1 - a) * sum_i w_i x_i + a * mean``; with ``update_std`` also
    ``std = (1 - a) * sqrt(sum_i w_i (x_i - mean)^2) + a * std`` (spread about the mean the
    samples were drawn around), floored at ``min_std * width``; without it ``std`` stays at
    ``init_std * width``. If no sample carries information the distribution is left unchanged.

    Randomness comes only from ``numpy.random.default_rng(seed)``: same problem, init and seed
    give a bit-identical result.
    """

    def __init__(self, config: MPPIConfig) -> None:
        self.config = config

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        """Minimize ``problem`` from ``init`` ``(D,)``; the result's population is the last
        generation ``(population, D)`` sorted best first (feasible-first ranking)."""
        cfg = self.config
        search = GaussianSearch.start(problem, init, seed, cfg)
        for _ in range(cfg.iterations):
            x = search.sample(cfg.population)
            c, v = evaluate(problem, x)
            order = search.log.record(x, c, v, cfg.population)

            w = path_integral_weights(c, v, cfg.temperature)
            if w is None:
                continue
            spread = np.sqrt(w @ (x - search.mean) ** 2) if cfg.update_std else None
            search.refit(w @ x, spread)
        return search.log.result(x, c, v, order)
