"""A fake SkeletonProposer: every order of the goal's chains, by brute force."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from caster_core.errors import BadInputError
from caster_core.planning import PlanningProblem, Skeleton, goal_chains, starts_with
from caster_core.plugin import Kind, PluginSpec

__all__ = ["FAKE_SKELETON_PROPOSER", "FakeSkeletonProposer"]


class FakeSkeletonProposer:
    """Every order of the goal atoms' chains with every choice of target, no other calls,
    sorted by their keys; the failed prefixes filtered out after listing them all."""

    def __init__(self, config: object = None) -> None:
        self.config = config

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        if limit < 1:
            raise BadInputError(f"fake skeleton proposer: limit must be at least 1, got {limit}", "ask for one skeleton or more")
        return tuple(self._listed(problem, failed_prefixes)[:limit])

    def _listed(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton]) -> list[Skeleton]:
        chains, _ = goal_chains(problem)
        found: set[Skeleton] = set()
        for order in itertools.permutations(range(len(chains))):
            for choice in itertools.product(*(chains[i] for i in order)):
                found.add(tuple(call for chain in choice for call in chain))
        ranked = sorted(found, key=lambda s: [c.key for c in s])
        return [s for s in ranked if not any(starts_with(s, tuple(f)) for f in failed_prefixes)]


FAKE_SKELETON_PROPOSER = PluginSpec(
    kind=Kind.SKELETON_PROPOSER,
    name="fake_skeleton_proposer",
    factory=FakeSkeletonProposer,
    summary="Fake: every order of the goal's pick-then-place chains, brute force.",
)
