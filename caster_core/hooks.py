"""pluggy hooks: 1:N extension points for observers and extra CLI commands.

A distribution adds hook implementations through the ``caster.hooks`` entry-point group, whose
value names a module or object with ``@hookimpl`` functions::

    [project.entry-points."caster.hooks"]
    my_observer = "my_package.observer"

The core's own observers (the per-stage log line) are registered through the same manager.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
from typing import Any

import pluggy

PROJECT = "caster"
HOOK_GROUP = "caster.hooks"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class CasterHookSpecs:
    """The hooks caster calls."""

    @hookspec
    def caster_stage_started(self, run_dir: Path, stage: str, plugin: str) -> None:
        """A stage is about to run (or be read from the cache)."""

    @hookspec
    def caster_stage_finished(
        self, run_dir: Path, stage: str, plugin: str, duration_s: float, cached: int, computed: int
    ) -> None:
        """A stage finished: ``cached`` items came from the run directory, ``computed`` were made."""

    @hookspec
    def caster_run_finished(self, run_dir: Path, summary: dict[str, Any]) -> None:
        """A pipeline run finished; ``summary`` is what ``summary.json`` holds."""

    @hookspec
    def caster_cli_commands(self, app: Any) -> None:
        """Add commands or sub-apps to the ``caster`` typer ``app``."""


def plugin_manager(extra: list[object] | None = None, load_entry_points: bool = True) -> pluggy.PluginManager:
    """A manager with the hook specs, the core's observers, ``extra`` implementations, and the
    installed ``caster.hooks`` entry points. An entry point that fails to load is skipped with
    a warning and listed in ``manager.caster_broken`` as ``(name, distribution, error)``."""
    from caster_core import observers
    from caster_core.logs import get_logger

    manager = pluggy.PluginManager(PROJECT)
    manager.add_hookspecs(CasterHookSpecs)
    manager.register(observers, name="caster_core.observers")
    broken: list[tuple[str, str, str]] = []
    if load_entry_points:
        for entry_point in metadata.entry_points(group=HOOK_GROUP):
            dist = getattr(entry_point, "dist", None)
            try:
                manager.register(entry_point.load(), name=entry_point.name)
            except Exception as exc:  # noqa: BLE001 - a broken hook plugin must not break caster
                broken.append((entry_point.name, dist.name if dist else "(unknown)", f"{type(exc).__name__}: {exc}"))
                get_logger().warning("hook plugin skipped", hook=broken[-1][0], distribution=broken[-1][1], error=broken[-1][2])
    for implementation in extra or []:
        manager.register(implementation)
    manager.caster_broken = broken  # type: ignore[attr-defined]
    return manager
