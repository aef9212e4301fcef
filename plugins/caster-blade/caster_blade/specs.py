"""Configs and specs of the ``pddl`` SkeletonProposer and the ``greedy`` Planner. Light:
imports nothing heavy.

Stage blocks::

    skeleton_proposer: {plugin: pddl}
    planner: {plugin: greedy, samples_per_skill: 8}
"""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["GREEDY", "PDDL", "GreedyConfig", "PddlConfig"]


class PddlConfig(PluginConfig):
    """How far ``pddl`` looks beyond the shortest plan."""

    extra_steps: int = Field(default=2, ge=0, le=8, description=(
        "Alternatives (after a failure) may be this many actions longer than the shortest plan."))
    max_nodes: int = Field(default=200_000, ge=1, description=(
        "Most search nodes one enumeration of alternatives visits; then it returns what it has found."))


PDDL = PluginSpec(
    kind=Kind.SKELETON_PROPOSER,
    name="pddl",
    factory="caster_blade.pddl:PddlProposer",
    config=PddlConfig,
    summary="Skeletons from the domain's hand-written PDDL operators and the facts classified from the twin, solved by pyperplan "
            "(breadth-first); failed prefixes pruned.",
    install_hint="pip install -e plugins/caster-blade",
)


class GreedyConfig(PluginConfig):
    """How many samples ``greedy`` draws per skill."""

    samples_per_skill: int = Field(default=8, ge=1, le=256, description=(
        "Trajectories sampled per skill; the first that passes the kinematic check is taken."))
    max_skeletons: int = Field(default=16, ge=1, description="Most skeletons asked of the proposer.")
    transit_margin_m: float = Field(default=0.01, ge=0.0, le=0.1, description=(
        "Clearance the transit to a skill's demonstrated start keeps from the scene's points and the table."))


GREEDY = PluginSpec(
    kind=Kind.PLANNER,
    name="greedy",
    factory="caster_blade.greedy:GreedyPlanner",
    config=GreedyConfig,
    summary="Each skeleton's skills in turn with their first kinematically feasible sample: no effect checks, no backtracking "
            "over samples (the BLADE baseline's execution).",
    install_hint="pip install -e plugins/caster-blade",
)
