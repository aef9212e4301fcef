"""Optimization problems with known answers, generated in code, for the optimizer contract.

Each builder returns a :class:`KnownProblem`: the problem, the initial guess the contract
starts from, the optimum ``x_star`` ``(D,)`` with its cost ``f_star``, and the tolerances the
contract accepts. :class:`RecordingProblem` wraps any problem and keeps every candidate it is
asked to evaluate, so a check can prove that none left the bounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from caster_core.problem import FunctionProblem
from caster_core.protocols import Problem
from caster_core.types import Bounds, Evaluation

__all__ = [
    "KnownProblem",
    "RecordingProblem",
    "shifted_quadratic",
    "boundary_optimum",
    "mostly_infeasible",
    "pushes_against_bounds",
]


@dataclass(frozen=True, eq=False)
class KnownProblem:
    """A problem with a known optimum and the tolerances a solution must meet.

    ``init`` ``(D,)`` is the starting guess (inside the bounds); ``x_star`` ``(D,)`` the
    optimum and ``f_star`` its cost. A solution ``x`` is accepted when
    ``||x - x_star||_2 <= x_tolerance`` and its total violation is ``<= violation_tolerance``.
    ``x_star`` is ``None`` where only feasibility is asked (``mostly_infeasible``).
    """

    problem: FunctionProblem
    init: NDArray[np.float64]
    x_star: NDArray[np.float64] | None
    f_star: float | None
    x_tolerance: float
    violation_tolerance: float

    @property
    def dimension(self) -> int:
        return self.problem.dimension


def shifted_quadratic(dimension: int = 24, seed: int = 0) -> KnownProblem:
    """``f(x) = sum_i h_i (x_i - x*_i)^2 + f*`` in the box ``[-2, 2]^D``.

    The curvatures ``h_i`` run evenly from 1 to 10 (condition number 10, dimensions shuffled);
    ``x*`` is drawn uniformly in ``[-1.2, 1.2]^D`` (off-centre, inside the bounds) and
    ``f* = 0.5``. The guess is the box centre, at distance ~3.8 from ``x*`` for ``D = 24``.
    Accepted: ``||x - x*||_2 <= 0.1`` (under 3 % of the starting distance; the cost gap is then
    at most 0.1, from ~73 at the guess). No constraints.
    """
    rng = np.random.default_rng(seed)
    x_star = rng.uniform(-1.2, 1.2, size=dimension)
    h = rng.permutation(np.linspace(1.0, 10.0, dimension))
    f_star = 0.5

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.sum(h * (x - x_star) ** 2, axis=1) + f_star

    bounds = Bounds(lower=np.full(dimension, -2.0), upper=np.full(dimension, 2.0))
    problem = FunctionProblem(bounds=bounds, cost=cost, name=f"shifted_quadratic_{dimension}d")
    return KnownProblem(problem, np.zeros(dimension), x_star, f_star, x_tolerance=0.1, violation_tolerance=0.0)


def boundary_optimum(dimension: int = 8, seed: int = 1) -> KnownProblem:
    """``min ||x - c||^2`` subject to ``a . x <= b``, in the box ``[-1, 1]^D``.

    ``a`` is a random unit vector and ``b = a . c - 0.3``, so the constraint cuts ``c`` off and
    the optimum is its projection onto the plane: ``x* = c - 0.3 a``, ``f* = 0.09``, on the
    constraint boundary. The violation column is ``max(a . x - b, 0)``. The guess is ``c``
    itself (infeasible). Accepted: ``||x - x*||_2 <= 0.06`` (a fifth of the starting distance)
    and violation ``<= 1e-9``. The plane is oblique to every axis, which slows diagonal-Gaussian
    samplers (CEM, MPPI) along it; the tolerance is set for them with margin.
    """
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.4, 0.4, size=dimension)
    a = rng.standard_normal(dimension)
    a /= np.linalg.norm(a)
    b = float(a @ c - 0.3)
    x_star = c - 0.3 * a

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.sum((x - c) ** 2, axis=1)

    def constraints(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.maximum(x @ a - b, 0.0)[:, None]

    bounds = Bounds(lower=-np.ones(dimension), upper=np.ones(dimension))
    if not bounds.contains(x_star):
        raise ValueError(f"seed {seed} puts the optimum outside the box; pick another seed")
    problem = FunctionProblem(bounds, cost, constraints, name=f"boundary_optimum_{dimension}d")
    return KnownProblem(problem, c.copy(), x_star, 0.09, x_tolerance=0.06, violation_tolerance=1e-9)


def mostly_infeasible(dimension: int = 6) -> KnownProblem:
    """Feasible only in a ball of radius 0.3 around ``p`` inside the box ``[-1, 1]^D``.

    The ball fills about 0.006 % of the box for ``D = 6``. The cost ``sum(x)`` falls away from
    the ball towards the lower corner, so the cheapest candidates are infeasible: an optimizer
    that ranks by cost alone returns an infeasible best. The violation column is
    ``max(||x - p|| - 0.3, 0)``; the guess lies 0.4 outside the ball. ``x_star`` is ``None``:
    only the ranking is judged (any feasible best is accepted).
    """
    p = np.linspace(0.2, 0.5, dimension)
    radius = 0.3
    direction = np.ones(dimension) / np.sqrt(dimension)

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.sum(x, axis=1)

    def constraints(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.maximum(np.linalg.norm(x - p, axis=1) - radius, 0.0)[:, None]

    bounds = Bounds(lower=-np.ones(dimension), upper=np.ones(dimension))
    init = p + (radius + 0.4) * direction
    problem = FunctionProblem(bounds, cost, constraints, name=f"mostly_infeasible_{dimension}d")
    return KnownProblem(problem, init, None, None, x_tolerance=np.inf, violation_tolerance=0.0)


def pushes_against_bounds(dimension: int = 5) -> KnownProblem:
    """A linear cost whose unconstrained minimum lies far outside the box.

    Box: lower ``-1 - 0.1 i``, upper ``0.5 + 0.2 i`` (asymmetric, per dimension); cost
    ``sum_i s_i x_i`` with alternating signs ``s``, so the optimum is the corner
    ``x*_i = lower_i`` where ``s_i > 0`` and ``upper_i`` where ``s_i < 0``. The guess sits 5 % of
    the width inside the bounds, next to the faces the cost pushes against, so a sampler
    that does not keep its candidates inside the box leaves it at once.
    """
    i = np.arange(dimension, dtype=np.float64)
    lower, upper = -1.0 - 0.1 * i, 0.5 + 0.2 * i
    signs = np.where(np.arange(dimension) % 2 == 0, 1.0, -1.0)
    x_star = np.where(signs > 0, lower, upper)
    init = x_star + signs * 0.05 * (upper - lower)

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return x @ signs

    problem = FunctionProblem(Bounds(lower, upper), cost, name=f"pushes_against_bounds_{dimension}d")
    return KnownProblem(problem, init, x_star, float(x_star @ signs), x_tolerance=np.inf, violation_tolerance=0.0)


@dataclass(eq=False)
class RecordingProblem:
    """Wraps a problem and records every batch of candidates ``(B, D)`` it evaluates."""

    inner: Problem
    batches: list[NDArray[np.float64]] = field(default_factory=list)

    @property
    def dimension(self) -> int:
        return self.inner.dimension

    @property
    def bounds(self) -> Bounds:
        return self.inner.bounds

    def evaluate(self, candidates: NDArray[np.float64]) -> Evaluation:
        evaluation = self.inner.evaluate(candidates)
        self.batches.append(np.array(candidates, dtype=np.float64, copy=True))
        return evaluation

    @property
    def evaluations(self) -> int:
        """How many candidates were evaluated in all."""
        return sum(int(b.shape[0]) for b in self.batches)

    def candidates(self) -> NDArray[np.float64]:
        """Every evaluated candidate ``(N, D)``, in the order asked."""
        if not self.batches:
            return np.zeros((0, self.dimension))
        return np.concatenate(self.batches, axis=0)
