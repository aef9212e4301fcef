"""A concrete :class:`~caster_core.protocols.Problem` built from plain functions.

The pipeline wraps simulator, feature extractor and constraints into a problem; tests, examples
and benchmarks build one from numpy functions instead::

    problem = FunctionProblem(
        bounds=Bounds(lower=-np.ones(3), upper=np.ones(3)),
        cost=lambda x: np.sum(x**2, axis=1),
        constraints=lambda x: np.maximum(x[:, :1] - 0.5, 0.0),  # x_0 <= 0.5
    )
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.types import Bounds, Evaluation

__all__ = ["FunctionProblem", "CostFn", "ConstraintFn"]

CostFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""Candidates ``(B, D)`` -> costs ``(B,)``."""

ConstraintFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""Candidates ``(B, D)`` -> violations ``(B, C)``, 0 where satisfied, > 0 by how much not."""


@dataclass(frozen=True, eq=False)
class FunctionProblem:
    """A box-bounded problem over vectors ``(D,)`` with a batched cost and optional constraints.

    ``cost`` maps candidates ``(B, D)`` to costs ``(B,)``; ``constraints`` (optional) maps them
    to violations ``(B, C)`` that are 0 where a constraint holds and > 0 by how much it is
    violated (write ``g(x) <= 0`` as ``max(g(x), 0)``). Both receive a read-only copy of the
    candidates. Without ``constraints`` every candidate is feasible (``C = 0``).
    """

    bounds: Bounds
    cost: CostFn
    constraints: ConstraintFn | None = None
    name: str = "function"

    @property
    def dimension(self) -> int:
        """``D``."""
        return self.bounds.dimension

    def evaluate(self, candidates: NDArray[np.float64]) -> Evaluation:
        """Costs ``(B,)`` and violations ``(B, C)`` of candidates ``(B, D)``.

        Raises ``ValueError`` when the candidates are not ``(B, D)`` or a function returns the
        wrong shape. Out-of-bounds candidates are evaluated as given; keeping inside the bounds
        is the optimizer's duty (the contract suite checks it).
        """
        x = np.array(candidates, dtype=np.float64, copy=True)
        if x.ndim != 2 or x.shape[1] != self.dimension:
            raise ValueError(f"{self.name}: candidates must be (B, {self.dimension}), got {x.shape}")
        x.setflags(write=False)
        batch = x.shape[0]
        costs = np.asarray(self.cost(x), dtype=np.float64)
        if costs.shape != (batch,):
            raise ValueError(f"{self.name}: cost must return ({batch},), got {costs.shape}")
        if self.constraints is None:
            violations = np.zeros((batch, 0))
        else:
            violations = np.asarray(self.constraints(x), dtype=np.float64)
            if violations.ndim != 2 or violations.shape[0] != batch:
                raise ValueError(f"{self.name}: constraints must return ({batch}, C), got {violations.shape}")
        return Evaluation(costs=costs, violations=violations)
