"""``caster plugins``: list, show and check installed plugins."""

from __future__ import annotations

import json
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from caster_core.cli.main import state
from caster_core.errors import BadInputError, ContractError
from caster_core.plugin import Kind
from caster_core.registry import PluginEntry

app = typer.Typer(help="List, inspect and check installed plugins.", no_args_is_help=True)


def _entry_data(entry: PluginEntry) -> dict[str, Any]:
    data: dict[str, Any] = {
        "kind": entry.kind.value,
        "name": entry.name,
        "status": entry.status,
        "distribution": entry.distribution,
        "version": entry.version,
    }
    if entry.spec is not None:
        data.update(
            summary=entry.spec.summary,
            contract_version=entry.spec.contract_version,
            capabilities=sorted(entry.spec.capabilities),
        )
    else:
        data["error"] = entry.error
    if not entry.installed:
        data.update(missing=list(entry.missing), install=entry.install)
    return data


_STATUS_STYLE = {"ok": "[green]ok[/]", "broken": "[red]broken[/]", "not installed": "[yellow]not installed[/]"}


def _note(entry: PluginEntry) -> str:
    """The list's last column: the summary, why it is broken, or what to install."""
    if entry.spec is None:
        return entry.error or ""
    if not entry.installed:
        return f"needs {', '.join(entry.missing)}: {entry.install}"
    return entry.spec.summary


def _console() -> Console:
    """Rich output; wide when piped so rows are not folded at 80 columns."""
    import sys

    return Console(width=None if sys.stdout.isatty() else 200)


def _type_name(annotation: Any) -> str:
    """A config field's type as a person reads it: ``int``, ``'reflect' | 'clip'``, ``Path | None``."""
    import typing

    if typing.get_origin(annotation) is typing.Literal:
        return " | ".join(repr(arg) for arg in typing.get_args(annotation))
    if isinstance(annotation, type) and not typing.get_args(annotation):
        return annotation.__name__
    return str(annotation).replace("typing.", "").replace("pathlib.", "")


def _kind(value: str | None) -> Kind | None:
    if value is None:
        return None
    try:
        return Kind(value)
    except ValueError:
        raise BadInputError(f"--kind {value!r} is not a plugin kind", f"kinds: {', '.join(k.value for k in Kind)}") from None


@app.command("list")
def list_plugins(
    ctx: typer.Context,
    kind: str | None = typer.Option(None, "--kind", help="Only this kind (e.g. optimizer)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON array on stdout."),
) -> None:
    """List installed plugins with their status; broken ones show why."""
    entries = state(ctx).registry.entries(_kind(kind))
    if as_json:
        typer.echo(json.dumps([_entry_data(e) for e in entries], indent=2))
        return
    table = Table("kind", "name", "status", "distribution", "version", "summary / error", box=None)
    for e in entries:
        table.add_row(e.kind.value, e.name, _STATUS_STYLE[e.status], e.distribution, e.version, escape(_note(e)))
    _console().print(table)


@app.command("show")
def show(ctx: typer.Context, name: str = typer.Argument(..., help="Plugin name, or KIND/NAME when names clash.")) -> None:
    """Show one plugin: where it comes from, its capabilities and every config field."""
    entry = state(ctx).registry.find(name)
    console = _console()
    data = _entry_data(entry)
    for key, value in data.items():
        console.print(f"[bold]{key}[/]: " + escape(", ".join(value) if isinstance(value, list) else str(value)))
    if entry.spec is None:
        return
    if not entry.installed:
        console.print("[bold]install[/]: " + escape(entry.install))
    elif entry.spec.install_hint:
        console.print("[bold]install[/]: " + escape(entry.spec.install_hint))
    table = Table("field", "type", "default", "description", box=None, title="config")
    for field_name, info in entry.spec.config.model_fields.items():
        annotation = _type_name(info.annotation)
        default = "(required)" if info.is_required() else repr(info.get_default(call_default_factory=True))
        table.add_row(field_name, escape(annotation), escape(default), escape(info.description or ""))
    console.print(table)


@app.command("check")
def check(
    ctx: typer.Context,
    name: str | None = typer.Argument(None, help="Plugin name, or KIND/NAME."),
    all_plugins: bool = typer.Option(False, "--all", help="Check every installed plugin."),
    select: list[str] = typer.Option([], "--select", "-k", help="Only checks whose name contains this (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object per plugin on stdout."),
) -> None:
    """Run the contract suite against plugins; exit 1 when any check fails or a plugin is broken.

    A NAME that plugins of several kinds share checks each of them (KIND/NAME picks one). A
    plugin whose extras are not installed fails when named, and is skipped by --all."""
    from caster_core.testing import check_plugin

    registry = state(ctx).registry
    if all_plugins == (name is not None):
        raise BadInputError("give a plugin NAME or --all (not both)", "for example: caster plugins check cem")
    if all_plugins:
        entries = registry.entries()
    else:  # a NAME that several kinds share (a sampler and an effect model) checks each of them
        same = [e for e in registry.entries() if e.name == name] if name and "/" not in name else []
        entries = same if len(same) > 1 else [registry.find(name)]  # type: ignore[arg-type]
    failed = 0
    for entry in entries:
        label = f"{entry.kind.value}/{entry.name}"
        origin = " ".join(filter(None, [entry.distribution, entry.version]))
        if entry.spec is None:
            failed += 1
            if as_json:
                typer.echo(json.dumps({"plugin": label, "passed": False, "error": entry.error}))
            else:
                typer.echo(f"{label}: BROKEN ({origin}): {entry.error}")
            continue
        if not entry.installed:
            failed += 0 if all_plugins else 1
            if as_json:
                typer.echo(json.dumps({"plugin": label, "passed": None if all_plugins else False, "not_installed": list(entry.missing), "install": entry.install}))
            else:
                typer.echo(f"{label}: {'SKIP' if all_plugins else 'NOT INSTALLED'} ({origin}): needs {', '.join(entry.missing)}: {entry.install}")
            continue

        def show_result(result: Any, label: str = label) -> None:
            if not as_json:
                mark = "PASS" if result.passed else "FAIL"
                line = f"  {mark} {result.check} ({result.duration_s:.2f} s)"
                typer.echo(line + (f": {result.message}" if not result.passed else ""))

        if not as_json:
            typer.echo(f"{label} ({origin})")
        report = check_plugin(entry.spec, select=select or None, on_result=show_result)
        if as_json:
            typer.echo(json.dumps({
                "plugin": label,
                "passed": report.passed,
                "checks": [{"check": r.check, "passed": r.passed, "duration_s": round(r.duration_s, 4), "message": r.message} for r in report.results],
            }))
        elif report.passed:
            typer.echo(f"  {len(report.results)} checks passed")
        failed += 0 if report.passed else 1
    if failed:
        missing = [e for e in entries if e.spec is not None and not e.installed and not all_plugins]
        raise ContractError(
            f"{failed} of {len(entries)} plugin(s) failed their contract checks",
            f"install the missing extras: {missing[0].install}" if missing and failed == len(missing)
            else "the FAIL lines above name each failing check; run one plugin with CASTER_DEBUG=1 for detail",
        )
