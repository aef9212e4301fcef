"""Config and spec of the ``enumerate`` SkeletonProposer. Light: imports nothing heavy.

Stage block::

    skeleton_proposer: {plugin: enumerate, max_extra_calls: 1}
"""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["ENUMERATE", "EnumerateConfig"]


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
