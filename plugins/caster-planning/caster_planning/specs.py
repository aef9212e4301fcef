"""Config and spec of the ``enumerate`` SkeletonProposer. Light: imports nothing heavy.

Stage block::

    skeleton_proposer: {plugin: enumerate, max_extra_calls: 1}
"""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["ENUMERATE", "STACK_DFS", "EnumerateConfig", "StackDfsConfig"]


class EnumerateConfig(PluginConfig):
    """How far ``enumerate`` looks beyond the goal's own skills."""

    max_extra_calls: int = Field(default=1, ge=0, le=4, description=(
        "Most skill calls a skeleton may add that touch no goal object (opening a door before a pick); "
        "skeletons with fewer come first."))


ENUMERATE = PluginSpec(
    kind=Kind.SKELETON_PROPOSER,
    name="enumerate",
    factory="caster_planning.enumerate:EnumerateProposer",
    config=EnumerateConfig,
    summary="Orderings of the learned skills over the goal's entities, shortest first, skeletons that repeat a failed prefix pruned. No model.",
    install_hint="pip install -e plugins/caster-planning",
)


class StackDfsConfig(PluginConfig):
    """How hard ``stack_dfs`` searches and what counts as a collision."""

    samples_per_skill: int = Field(default=8, ge=1, le=256, description="M: trajectories (and effects) sampled per skill expansion.")
    max_expansions: int = Field(default=8, ge=1, description="Most node expansions per skeleton before it counts as failed.")
    max_skeletons: int = Field(default=16, ge=1, description="Most skeletons asked of the proposer.")
    max_total_expansions: int = Field(default=48, ge=1, description=(
        "Most node expansions computed over all skeletons (one a skeleton shares with an earlier is free); then the search ends with the best partial plan (a count, not a clock, "
        "so that the plan does not depend on the machine)."))
    collision_distance_m: float = Field(default=0.005, gt=0.0, le=0.05, description=(
        "A predicted entity's point this close to another entity's point touches it."))
    collision_min_points: int = Field(default=5, ge=1, description="Touching points that make a collision (fewer are noise).")
    transit_margin_m: float = Field(default=0.01, ge=0.0, le=0.1, description="Clearance the transit keeps from the scene's points and the table.")
    use_effects: bool = Field(default=True, description=(
        "Predict each skill's effect with the effect model; off (the ablation without effect model): entities stay where "
        "the first pictures show them."))
    sweep_margin_m: float | None = Field(default=0.0, ge=0.0, le=0.1, description=(
        "Clearance a sampled trajectory's arm must keep from the entities the skill does not act on (the collision spheres "
        "are already 1-2 cm larger than the links); null: not checked."))


STACK_DFS = PluginSpec(
    kind=Kind.PLANNER,
    name="stack_dfs",
    factory="caster_planning.stack_dfs:StackDfsPlanner",
    config=StackDfsConfig,
    summary="Depth-first search over skeletons with M sampled trajectories per skill, transit, predicted effects, collision rejection and backtracking.",
    install_hint="pip install -e plugins/caster-planning",
)
