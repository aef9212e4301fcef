"""The ``enumerate`` SkeletonProposer: every skeleton the learned skills allow, in a stated
order, without a model.

For each goal atom ``verb(X, T)`` the library's calls give chains
(:func:`caster_core.planning.goal_chains`): the calls on ``X`` alone (``pick[X]``; none is
fine), then one call on ``(X, T)``, or on ``X`` and any other anchor when the target is ``?``.
Calls that touch no goal object are extras (``open[door,cabinet]``). A skeleton is the atoms' chains in some order, each chain unbroken,
with up to ``max_extra_calls`` distinct extras, each placed before a chain.

Order: fewer extras first; then, position by position, an extra before a chain, extras in
the library's sorted order, atoms in the goal's order, targets in the library's sorted order.
So the goal's own chains in the written order come first, and ``open`` before ``pick`` comes
before ``pick`` before ``open``. The search is depth-first and lazy: a prefix that starts with
a failed prefix is cut with everything below it, so four mugs over four pegs (6144 skeletons
without extras) cost only the skeletons actually returned.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from caster_core.errors import BadInputError
from caster_core.planning import PlanningProblem, Skeleton, SkillCall, goal_chains, starts_with
from caster_planning.specs import EnumerateConfig

__all__ = ["EnumerateProposer"]


class EnumerateProposer:
    """Skeletons by enumeration (module docstring)."""

    def __init__(self, config: EnumerateConfig | None = None) -> None:
        self.config = config or EnumerateConfig()

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        """Up to ``limit`` skeletons for ``problem``, best first, none starting with any of
        ``failed_prefixes``."""
        if limit < 1:
            raise BadInputError(f"skeleton_proposer 'enumerate': limit must be at least 1, got {limit}", "ask for one skeleton or more")
        failed = tuple(tuple(p) for p in failed_prefixes)
        out: list[Skeleton] = []
        for skeleton in self._all(problem, failed):
            out.append(skeleton)
            if len(out) == limit:
                break
        return tuple(out)

    def _all(self, problem: PlanningProblem, failed: tuple[Skeleton, ...]) -> Iterator[Skeleton]:
        chains, extras = goal_chains(problem)
        if any(not options for options in chains):
            return

        def cut(prefix: Skeleton) -> bool:
            return any(starts_with(prefix, f) for f in failed)

        def grow(prefix: Skeleton, atoms_left: tuple[int, ...], extras_left: tuple[SkillCall, ...], extra_budget: int) -> Iterator[Skeleton]:
            if not atoms_left and extra_budget == 0:
                yield prefix
                return
            if extra_budget > 0 and atoms_left:  # an extra after the last chain serves no goal
                for k, extra in enumerate(extras_left):
                    longer = prefix + (extra,)
                    if not cut(longer):
                        yield from grow(longer, atoms_left, extras_left[:k] + extras_left[k + 1:], extra_budget - 1)
            for i in atoms_left:
                rest = tuple(j for j in atoms_left if j != i)
                for chain in chains[i]:
                    longer = prefix
                    for call in chain:
                        longer = longer + (call,)
                        if cut(longer):
                            break
                    else:
                        yield from grow(longer, rest, extras_left, extra_budget)

        for budget in range(min(self.config.max_extra_calls, len(extras)) + 1):
            yield from grow((), tuple(range(len(chains))), extras, budget)
