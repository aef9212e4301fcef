"""Deliberately broken skeleton proposers: each breaks exactly one check (see
:data:`PLANNING_INTENDED_FAILURES`); :mod:`caster_core.testing.fakes.broken` lists them with
the other broken fakes."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from caster_core.planning import PlanningProblem, Skeleton
from caster_core.plugin import PluginSpec
from caster_core.testing.fakes.planning import FAKE_SKELETON_PROPOSER, FakeSkeletonProposer


class BrokenOverLimitSkeletonProposer(FakeSkeletonProposer):
    """Returns two skeletons when asked for one."""

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        return super().propose(problem, failed_prefixes, max(limit, 2) if limit >= 1 else limit)


class BrokenUnprunedSkeletonProposer(FakeSkeletonProposer):
    """Forgets the failed prefixes."""

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        return super().propose(problem, (), limit)


class BrokenShufflingSkeletonProposer(FakeSkeletonProposer):
    """Turns its list one place further on every call."""

    def __init__(self, config: object = None) -> None:
        super().__init__(config)
        self._calls = itertools.count()

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        super().propose(problem, failed_prefixes, limit)  # the limit's check
        listed = self._listed(problem, failed_prefixes)
        if listed:
            turn = next(self._calls) % len(listed)
            listed = listed[turn:] + listed[:turn]
        return tuple(listed[:limit])


class BrokenUnfinishedSkeletonProposer(FakeSkeletonProposer):
    """Where no skill achieves an atom, proposes the picks anyway."""

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        out = super().propose(problem, failed_prefixes, limit)
        if out:
            return out
        return (tuple(c for a in problem.atoms for c in problem.skills if c.entities == (a.object,)),)


class BrokenSilentLimitSkeletonProposer(FakeSkeletonProposer):
    """Returns nothing for limit 0 instead of saying it is wrong."""

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        return () if limit < 1 else super().propose(problem, failed_prefixes, limit)


def _broken(name: str, factory: type, summary: str) -> PluginSpec:
    return PluginSpec(kind=FAKE_SKELETON_PROPOSER.kind, name=name, factory=factory, summary=f"Broken on purpose: {summary}")


BROKEN_OVER_LIMIT_SKELETON_PROPOSER = _broken("broken_fake_skeleton_proposer_over_limit", BrokenOverLimitSkeletonProposer,
                                              "two skeletons for limit 1.")
BROKEN_UNPRUNED_SKELETON_PROPOSER = _broken("broken_fake_skeleton_proposer_unpruned", BrokenUnprunedSkeletonProposer,
                                            "forgets the failed prefixes.")
BROKEN_SHUFFLING_SKELETON_PROPOSER = _broken("broken_fake_skeleton_proposer_shuffling", BrokenShufflingSkeletonProposer,
                                             "another order on every call.")
BROKEN_UNFINISHED_SKELETON_PROPOSER = _broken("broken_fake_skeleton_proposer_unfinished", BrokenUnfinishedSkeletonProposer,
                                              "picks without a place for an unachievable goal.")
BROKEN_SILENT_LIMIT_SKELETON_PROPOSER = _broken("broken_fake_skeleton_proposer_silent_limit", BrokenSilentLimitSkeletonProposer,
                                                "nothing, and no error, for limit 0.")

PLANNING_INTENDED_FAILURES: dict[str, str] = {
    BROKEN_OVER_LIMIT_SKELETON_PROPOSER.name: "skeleton_proposer.skeletons_well_formed",
    BROKEN_UNPRUNED_SKELETON_PROPOSER.name: "skeleton_proposer.failed_prefixes_pruned",
    BROKEN_SHUFFLING_SKELETON_PROPOSER.name: "skeleton_proposer.deterministic",
    BROKEN_UNFINISHED_SKELETON_PROPOSER.name: "skeleton_proposer.open_targets_are_the_planners",
    BROKEN_SILENT_LIMIT_SKELETON_PROPOSER.name: "skeleton_proposer.bad_limit_is_clear_error",
}
"""Broken skeleton proposer's spec name -> the one check it must fail."""

BROKEN_PLANNING_SPECS: tuple[PluginSpec, ...] = tuple(
    spec for spec in globals().copy().values() if isinstance(spec, PluginSpec) and spec.name in PLANNING_INTENDED_FAILURES
)
"""Every broken skeleton proposer's spec."""
