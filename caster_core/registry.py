"""Discovery of installed plugins through entry points, one group per kind.

Loading an entry point imports only the plugin's spec module. A plugin whose module raises on
import, or whose entry point does not name a valid :class:`PluginSpec`, is kept as a *broken*
entry with its distribution and the error; it never breaks other plugins or commands.

An entry point may name the extras of its distribution that the plugin needs
(``wan22 = "caster_diffusers.specs:WAN22 [models]"``). While a requirement of those extras is
not installed, the entry is listed as *not installed* with the pip command that installs it; its
spec (a light config model) still loads, so configs validate and schemas list it. Only
distribution metadata is read: nothing of the missing packages is imported.

Plugins under development can be used without installing a distribution:
``CASTER_PLUGINS="my_module:SPEC,other_module:specs"`` adds each named :class:`PluginSpec`
(or iterable of specs, or function returning them) to what the entry points provide.
"""

from __future__ import annotations

import difflib
import importlib
import json
import os
import re
import urllib.parse
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from caster_core.errors import PluginLoadError, UnknownPluginError
from caster_core.logs import get_logger
from caster_core.plugin import CONTRACT_VERSION, ENTRY_POINT_GROUPS, Kind, PluginSpec
from caster_core.specs import PluginConfig


@dataclass(frozen=True)
class PluginEntry:
    """One installed plugin as found: its spec, or the reason it could not be loaded."""

    kind: Kind
    name: str
    distribution: str
    version: str
    target: str
    spec: PluginSpec | None = None
    error: str | None = None
    missing: tuple[str, ...] = ()
    install: str = ""

    @property
    def ok(self) -> bool:
        """The spec loaded (its config validates), whether or not its extras are installed."""
        return self.spec is not None

    @property
    def installed(self) -> bool:
        """Every requirement of the extras the entry point names is installed."""
        return not self.missing

    @property
    def status(self) -> str:
        if not self.ok:
            return "broken"
        return "ok" if self.installed else "not installed"


_REQUIREMENT_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")
_EXTRA_MARKER = re.compile(r"""extra\s*==\s*['"]([^'"]+)['"]""")


def _normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _is_installed(name: str) -> bool:
    try:
        metadata.distribution(name)
    except metadata.PackageNotFoundError:
        return False
    return True


def missing_requirements(dist: metadata.Distribution, extras: Iterable[str]) -> tuple[str, ...]:
    """Names of the requirements of ``dist``'s ``extras`` that no installed distribution provides
    (presence only; versions are not compared)."""
    wanted = {_normalize(extra) for extra in extras}
    missing = []
    for requirement in dist.requires or []:
        spec, _, marker = requirement.partition(";")
        extra = _EXTRA_MARKER.search(marker)
        name = _REQUIREMENT_NAME.match(spec)
        if extra is None or name is None or _normalize(extra.group(1)) not in wanted:
            continue
        if not _is_installed(name.group(1)) and name.group(1) not in missing:
            missing.append(name.group(1))
    return tuple(missing)


def install_command(dist: metadata.Distribution, extras: Iterable[str]) -> str:
    """The pip command that installs ``dist`` with ``extras``: from the folder it was installed
    from (``-e`` when editable, relative to the current directory when inside it), else by name."""
    suffix = f"[{','.join(extras)}]"
    try:
        direct = json.loads(dist.read_text("direct_url.json") or "{}")
    except ValueError:
        direct = {}
    url = str(direct.get("url", ""))
    if url.startswith("file://"):
        folder = urllib.parse.unquote(url.removeprefix("file://"))
        try:
            relative = os.path.relpath(folder)
            folder = folder if relative.startswith("..") else relative
        except ValueError:  # another drive on Windows
            pass
        editable = "-e " if direct.get("dir_info", {}).get("editable") else ""
        return f"pip install {editable}'{folder}{suffix}'"
    return f"pip install '{dist.metadata['Name']}{suffix}'"


def _load_entry(kind: Kind, entry_point: metadata.EntryPoint) -> PluginEntry:
    dist = getattr(entry_point, "dist", None)
    base = dict(
        kind=kind,
        name=entry_point.name,
        distribution=dist.name if dist else "(unknown)",
        version=dist.version if dist else "",
        target=entry_point.value,
    )
    try:
        spec = entry_point.load()
    except BaseException as exc:  # noqa: BLE001 - a plugin's import must never take us down
        if isinstance(exc, KeyboardInterrupt):
            raise
        return PluginEntry(**base, error=f"import failed: {type(exc).__name__}: {exc}")
    if not isinstance(spec, PluginSpec):
        return PluginEntry(**base, error=f"entry point names a {type(spec).__name__}, not a PluginSpec")
    if spec.kind != kind or spec.name != entry_point.name:
        return PluginEntry(
            **base,
            error=f"spec says {spec.kind.value} '{spec.name}' but the entry point is {kind.value} '{entry_point.name}'",
        )
    if spec.contract_version > CONTRACT_VERSION:
        return PluginEntry(
            **base,
            error=f"implements contract v{spec.contract_version}; this caster-core checks v{CONTRACT_VERSION}: upgrade caster-core",
        )
    extras = tuple(getattr(entry_point, "extras", ()) or ())
    if dist is not None and extras:
        missing = missing_requirements(dist, extras)
        if missing:
            return PluginEntry(**base, spec=spec, missing=missing, install=install_command(dist, extras))
    return PluginEntry(**base, spec=spec)


EXTRA_PLUGINS_ENV = "CASTER_PLUGINS"


def _extra_entries(value: str) -> list[PluginEntry]:
    """Entries for the ``module:attribute`` items of a ``CASTER_PLUGINS`` value."""
    entries = []
    for target in filter(None, (item.strip() for item in value.split(","))):
        module_name, _, attribute = target.partition(":")
        base = dict(distribution=EXTRA_PLUGINS_ENV, version="", target=target)
        try:
            found = getattr(importlib.import_module(module_name), attribute)
        except Exception as exc:  # noqa: BLE001 - a bad item must not break caster
            get_logger().warning(f"{EXTRA_PLUGINS_ENV} item skipped", target=target, error=f"{type(exc).__name__}: {exc}")
            continue
        if callable(found) and not isinstance(found, PluginSpec):
            found = found()
        specs = [found] if isinstance(found, PluginSpec) else list(found)
        for spec in specs:
            if isinstance(spec, PluginSpec):
                entries.append(PluginEntry(kind=spec.kind, name=spec.name, **base, spec=spec))
    return entries


class Registry:
    """The plugins available to a run, by kind and name."""

    def __init__(self, entries: Iterable[PluginEntry]) -> None:
        self._entries: dict[tuple[Kind, str], PluginEntry] = {}
        for entry in entries:
            self._entries.setdefault((entry.kind, entry.name), entry)

    @classmethod
    def discover(cls) -> Registry:
        """Every plugin installed in this environment, plus those ``CASTER_PLUGINS`` names
        (which win on a name clash)."""
        entries = _extra_entries(os.environ.get(EXTRA_PLUGINS_ENV, ""))
        for kind, group in ENTRY_POINT_GROUPS.items():
            for entry_point in sorted(metadata.entry_points(group=group), key=lambda e: e.name):
                entries.append(_load_entry(kind, entry_point))
        return cls(entries)

    @classmethod
    def from_specs(cls, specs: Iterable[PluginSpec], distribution: str = "(in-process)") -> Registry:
        """A registry of specs given directly (tests, notebooks)."""
        return cls(
            PluginEntry(kind=s.kind, name=s.name, distribution=distribution, version="", target=repr(s.factory), spec=s)
            for s in specs
        )

    def merged(self, other: Registry) -> Registry:
        """This registry with ``other``'s entries added (``other`` wins on a name clash)."""
        return Registry([*other.entries(), *self.entries()])

    def entries(self, kind: Kind | str | None = None) -> list[PluginEntry]:
        """Entries sorted by kind then name, ok and broken alike."""
        kinds = list(Kind) if kind is None else [Kind(kind)]
        order = {k: i for i, k in enumerate(kinds)}
        found = [e for e in self._entries.values() if e.kind in order]
        return sorted(found, key=lambda e: (order[e.kind], e.name))

    def names(self, kind: Kind | str) -> list[str]:
        """Names of the loadable plugins of ``kind``."""
        return [e.name for e in self.entries(kind) if e.ok]

    def find(self, name: str, kind: Kind | str | None = None) -> PluginEntry:
        """The entry called ``name`` (``KIND/NAME`` or ``kind=`` disambiguates)."""
        if "/" in name and kind is None:
            kind, name = name.split("/", 1)
        candidates = [e for e in self.entries(kind) if e.name == name]
        if len(candidates) == 1:
            return candidates[0]
        if len(candidates) > 1:
            options = ", ".join(f"{e.kind.value}/{e.name}" for e in candidates)
            raise UnknownPluginError(f"'{name}' names several plugins: {options}", f"write one of: {options}")
        raise self._unknown(name, kind)

    def get(self, kind: Kind | str, name: str) -> PluginSpec:
        """The loadable spec of ``kind``/``name``; raises a clear error otherwise."""
        entry = self.find(name, Kind(kind))
        if entry.spec is None:
            raise PluginLoadError(
                f"{entry.kind.value} '{name}' from {entry.distribution} {entry.version} is broken: {entry.error}",
                f"reinstall {entry.distribution}, or see `caster plugins show {entry.kind.value}/{name}`",
            )
        return entry.spec

    def create(self, kind: Kind | str, name: str, config: PluginConfig | Mapping[str, Any] | None = None) -> Any:
        """Build the plugin ``kind``/``name`` from ``config``."""
        entry = self.find(name, Kind(kind))
        if entry.spec is not None and not entry.installed:
            raise PluginLoadError(
                f"{entry.kind.value} '{name}' is not installed: {entry.distribution} needs {', '.join(entry.missing)}",
                f"install them: {entry.install}",
            )
        return self.get(kind, name).create(config)

    def _unknown(self, name: str, kind: Kind | str | None) -> UnknownPluginError:
        pool = self.entries(kind)
        installed = sorted({e.name for e in pool})
        what = f"{Kind(kind).value} plugin" if kind is not None else "plugin"
        close = difflib.get_close_matches(name, installed, n=1, cutoff=0.5)
        hint = f"did you mean '{close[0]}'? " if close else ""
        hint += f"installed: {', '.join(installed) or 'none'}"
        return UnknownPluginError(f"no {what} named '{name}'", hint)
