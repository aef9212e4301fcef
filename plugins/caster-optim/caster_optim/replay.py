"""The optimizer of the Retarget baseline: evaluate the initial guess once and return it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.protocols import Problem
from caster_core.types import OptResult
from caster_optim.common import RunLog, check_init, check_seed, evaluate
from caster_optim.specs import ReplayConfig


class ReplayOptimizer:
    """Returns ``init`` unchanged as ``best``; the population is ``[init]`` ``(1, D)`` and the
    history has one iteration with one evaluation. The seed is checked but unused."""

    def __init__(self, config: ReplayConfig) -> None:
        self.config = config

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        check_seed(seed)
        x = check_init(init, problem.bounds)[None, :]
        c, v = evaluate(problem, x)
        log = RunLog()
        order = log.record(x, c, v, 1)
        return log.result(x, c, v, order)
