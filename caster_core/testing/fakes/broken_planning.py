"""Deliberately broken skeleton proposers and planners: each breaks exactly one check (see
:data:`PLANNING_INTENDED_FAILURES`); :mod:`caster_core.testing.fakes.broken` lists them with
the other broken fakes."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from unittest import mock

import numpy as np

from caster_core.planning import PlanningProblem, Skeleton
from caster_core.plugin import PluginSpec
from caster_core.skill_planning import Plan, SkillLibrary, SkillScene
from caster_core.testing.fakes.planner import FAKE_PLANNER, FakeGreedyPlanner, block_problem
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


class BrokenLimitlessPlanner(FakeGreedyPlanner):
    """Turns the last joint of every step a full turn past its limit."""

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        plan = super().plan(problem, scene, library, proposer, transit, seed)
        steps = tuple(dataclasses.replace(s, q=s.q + np.r_[np.zeros(s.q.shape[1] - 1), 2 * np.pi]) for s in plan.steps)
        return dataclasses.replace(plan, steps=steps)


class BrokenBlindPlanner(FakeGreedyPlanner):
    """Never looks at predicted collisions."""

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        with mock.patch("caster_core.testing.fakes.planner.effect_collisions", lambda *args, **kwargs: ()):
            return super().plan(problem, scene, library, proposer, transit, seed)


class BrokenPartialPlanner(FakeGreedyPlanner):
    """Where no skeleton works, returns the first skill alone as the plan."""

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        plan = super().plan(problem, scene, library, proposer, transit, seed)
        if plan.found:
            return plan
        alone = super().plan(block_problem("put(block, pad_b)"), scene, library, proposer, transit, seed)
        return dataclasses.replace(plan, steps=alone.steps[:1], reason="")


class BrokenDriftingPlanner(FakeGreedyPlanner):
    """Moves its seed on with every call."""

    def __init__(self, config: object = None) -> None:
        super().__init__(config)  # type: ignore[arg-type]
        self._calls = itertools.count()

    def _seed(self, seed: int, depth: int) -> int:
        return super()._seed(seed, depth) + 7919 * next(self._calls)


class BrokenUpsideDownPlanner(FakeGreedyPlanner):
    """Lists the solution from the goal up to the root."""

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        plan = super().plan(problem, scene, library, proposer, transit, seed)
        return dataclasses.replace(plan, solution=tuple(reversed(plan.solution)))


def _broken(name: str, factory: type, summary: str, kind: object = FAKE_SKELETON_PROPOSER.kind) -> PluginSpec:
    capabilities = FAKE_PLANNER.capabilities if kind == FAKE_PLANNER.kind else frozenset()
    return PluginSpec(kind=kind, name=name, factory=factory, capabilities=capabilities,  # type: ignore[arg-type]
                      summary=f"Broken on purpose: {summary}")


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

BROKEN_LIMITLESS_PLANNER = _broken("broken_fake_planner_limitless", BrokenLimitlessPlanner, "joint paths past the limits.", FAKE_PLANNER.kind)
BROKEN_BLIND_PLANNER = _broken("broken_fake_planner_blind", BrokenBlindPlanner, "ignores predicted collisions.", FAKE_PLANNER.kind)
BROKEN_PARTIAL_PLANNER = _broken("broken_fake_planner_partial", BrokenPartialPlanner, "a partial plan for an unreachable goal.",
                                 FAKE_PLANNER.kind)
BROKEN_DRIFTING_PLANNER = _broken("broken_fake_planner_drifting", BrokenDriftingPlanner, "another seed on every call.", FAKE_PLANNER.kind)
BROKEN_UPSIDE_DOWN_PLANNER = _broken("broken_fake_planner_upside_down", BrokenUpsideDownPlanner, "the solution path reversed.",
                                     FAKE_PLANNER.kind)

PLANNING_INTENDED_FAILURES: dict[str, str] = {
    BROKEN_LIMITLESS_PLANNER.name: "planner.plan_is_executable",
    BROKEN_BLIND_PLANNER.name: "planner.predicted_collision_avoided",
    BROKEN_PARTIAL_PLANNER.name: "planner.unreachable_goal_has_no_plan",
    BROKEN_DRIFTING_PLANNER.name: "planner.deterministic",
    BROKEN_UPSIDE_DOWN_PLANNER.name: "planner.solution_is_a_tree_path",
    BROKEN_OVER_LIMIT_SKELETON_PROPOSER.name: "skeleton_proposer.skeletons_well_formed",
    BROKEN_UNPRUNED_SKELETON_PROPOSER.name: "skeleton_proposer.failed_prefixes_pruned",
    BROKEN_SHUFFLING_SKELETON_PROPOSER.name: "skeleton_proposer.deterministic",
    BROKEN_UNFINISHED_SKELETON_PROPOSER.name: "skeleton_proposer.open_targets_are_the_planners",
    BROKEN_SILENT_LIMIT_SKELETON_PROPOSER.name: "skeleton_proposer.bad_limit_is_clear_error",
}
"""Broken skeleton proposer's or planner's spec name -> the one check it must fail."""

BROKEN_PLANNING_SPECS: tuple[PluginSpec, ...] = tuple(
    spec for spec in globals().copy().values() if isinstance(spec, PluginSpec) and spec.name in PLANNING_INTENDED_FAILURES
)
"""Every broken skeleton proposer's and planner's spec."""
