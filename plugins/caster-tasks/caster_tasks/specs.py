"""The ``paper`` TaskSuite's spec. Light: imports neither the suite nor the kinematics."""

from __future__ import annotations

from caster_core.plugin import Kind, PluginSpec

__all__ = ["CABINET", "MUG_TREE", "PAPER"]

PAPER = PluginSpec(
    kind=Kind.TASK_SUITE,
    name="paper",
    factory="caster_tasks.suite:PaperSuite",
    summary="The paper's twelve tabletop tasks (pick-and-place, pouring, stacking, hinges, drawing) with scripted references.",
    capabilities=frozenset({"reference"}),
    install_hint="pip install -e plugins/caster-tasks",
)

MUG_TREE = PluginSpec(
    kind=Kind.DOMAIN,
    name="mug_tree",
    factory="caster_tasks.domains.mug_tree:MugTreeDomain",
    summary="Mugs of two heights and a mug tree with low and high pegs (layouts sc/gc/lh, goals hang(MUG, PEG), a scripted teleoperator).",
    install_hint="pip install -e plugins/caster-tasks",
)

CABINET = PluginSpec(
    kind=Kind.DOMAIN,
    name="cabinet",
    factory="caster_tasks.domains.cabinet:CabinetDomain",
    summary="A cabinet whose hinged door must be opened before the things inside can be fetched to a tray "
            "(layouts sc/gc/lh, goals fetch(THING, tray) [then ...], a scripted teleoperator).",
    install_hint="pip install -e plugins/caster-tasks",
)
