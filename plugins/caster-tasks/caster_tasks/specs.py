"""The ``paper`` TaskSuite's spec. Light: imports neither the suite nor the kinematics."""

from __future__ import annotations

from caster_core.plugin import Kind, PluginSpec

__all__ = ["PAPER"]

PAPER = PluginSpec(
    kind=Kind.TASK_SUITE,
    name="paper",
    factory="caster_tasks.suite:PaperSuite",
    summary="The paper's twelve tabletop tasks (pick-and-place, pouring, stacking, hinges, drawing) with scripted references.",
    capabilities=frozenset({"reference"}),
    install_hint="pip install -e plugins/caster-tasks",
)
