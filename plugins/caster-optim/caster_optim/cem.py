"""The cross-entropy method over a box-bounded vector, with feasible-first elites."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from caster_core.protocols import Problem
from caster_core.types import OptResult
from caster_optim.common import GaussianSearch, evaluate
from caster_optim.specs import CEMConfig


class CrossEntropyOptimizer:
    """Diagonal-Gaussian CEM.

    Per iteration: draw the generation around ``mean`` with per-dimension ``std`` (sample 0 is
    the mean itself, so iteration 0 evaluates ``init``), move the samples into the box
    (``config.boundary``), evaluate them, rank feasible-first
    (:mod:`caster_core.ranking`), and refit on the ``ceil(elite_fraction * population)``
    best: ``mean = (1 - a) * elite_mean + a * mean`` and
    ``std = max((1 - a) * spread + a * std, min_std * width)``, where ``spread`` is the elites'
    root-mean-square deviation from the mean they were drawn around (not from their own
    mean, which collapses the std while the mean is still travelling). The ``keep_elites``
    best of a generation join the next one with their known costs (not evaluated again), so
    an iteration evaluates ``population - keep_elites`` new candidates (the first: all).

    Samples outside the box are reflected at its faces by default (``boundary="reflect"``):
    clipping would pile many samples onto a face, and the refitted std would then follow the
    pile instead of the cost; ``"clip"`` is available for optima known to sit on the bounds.

    Randomness comes only from ``numpy.random.default_rng(seed)``: same problem, init and seed
    give a bit-identical result.
    """

    def __init__(self, config: CEMConfig) -> None:
        self.config = config

    @property
    def num_elites(self) -> int:
        return max(1, math.ceil(self.config.elite_fraction * self.config.population - 1e-9))

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        """Minimize ``problem`` from ``init`` ``(D,)``; the result's population is the last
        generation ``(population, D)`` sorted best first."""
        cfg = self.config
        search = GaussianSearch.start(problem, init, seed, cfg)
        dimension = problem.bounds.dimension
        kept_x, kept_c, kept_v = np.zeros((0, dimension)), np.zeros(0), np.zeros(0)
        for _ in range(cfg.iterations):
            fresh = cfg.population - kept_x.shape[0]
            samples = search.sample(fresh)
            costs, violations = evaluate(problem, samples)
            x = np.concatenate([kept_x, samples])
            c = np.concatenate([kept_c, costs])
            v = np.concatenate([kept_v, violations])
            order = search.log.record(x, c, v, fresh)

            elites = x[order[: self.num_elites]]
            search.refit(elites.mean(axis=0), np.sqrt(np.mean((elites - search.mean) ** 2, axis=0)))
            keep = order[: cfg.keep_elites]
            kept_x, kept_c, kept_v = x[keep], c[keep], v[keep]
        return search.log.result(x, c, v, order)
