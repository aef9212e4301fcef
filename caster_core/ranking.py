"""Feasible-first ranking of optimizer candidates, the rule of the Optimizer protocol.

The rule (the Optimizer protocol's):

1. a candidate is *feasible* when its cost is finite and its total violation is exactly 0;
2. every feasible candidate ranks ahead of every infeasible one;
3. feasible candidates rank by cost, lowest first;
4. infeasible candidates rank by total violation, lowest first; a non-finite cost (NaN, inf)
   or violation counts as an infinite violation;
5. ties keep the input order (the sort is stable), so ranking is deterministic.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["total_violation", "feasible_mask", "rank_keys", "rank_order", "ranks_ahead"]


def total_violation(costs: ArrayLike, violations: ArrayLike) -> NDArray[np.float64]:
    """``(B,)`` total violation from costs ``(B,)`` and violations ``(B,)`` or ``(B, C)``;
    ``inf`` where the cost or the violation is not finite."""
    c = np.asarray(costs, dtype=np.float64)
    v = np.asarray(violations, dtype=np.float64)
    if v.ndim == 2:
        v = v.sum(axis=1)
    if c.ndim != 1 or v.shape != c.shape:
        raise ValueError(f"costs must be (B,) and violations (B,) or (B, C); got {c.shape} and {v.shape}")
    return np.where(np.isfinite(c) & np.isfinite(v), v, np.inf)


def feasible_mask(costs: ArrayLike, violations: ArrayLike) -> NDArray[np.bool_]:
    """``bool (B,)``: finite cost and zero total violation."""
    return total_violation(costs, violations) == 0.0


def rank_keys(costs: ArrayLike, violations: ArrayLike) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """``(infeasible, value)`` per candidate, both ``(B,)``: sorting by ``infeasible`` then
    ``value`` is the ranking (``value`` is the cost if feasible, else the total violation)."""
    c = np.asarray(costs, dtype=np.float64)
    v = total_violation(c, violations)
    infeasible = v != 0.0
    return infeasible, np.where(infeasible, v, c)


def rank_order(costs: ArrayLike, violations: ArrayLike) -> NDArray[np.intp]:
    """Indices ``(B,)`` that sort the candidates best first."""
    infeasible, value = rank_keys(costs, violations)
    return np.lexsort((value, infeasible))


def ranks_ahead(cost_a: float, violation_a: float, cost_b: float, violation_b: float) -> bool:
    """Whether candidate a ranks strictly ahead of candidate b."""
    (inf_a, inf_b), (val_a, val_b) = rank_keys([cost_a, cost_b], [violation_a, violation_b])
    if inf_a != inf_b:
        return bool(inf_b)
    return bool(val_a < val_b)
