"""The contract-check machinery: a registry of checks chosen by kind and capabilities.

A check is a plain function ``check(ctx: CheckContext) -> None`` that raises
:class:`ContractFailure` (or ``AssertionError``) when the plugin breaks the contract. Register it
with :func:`contract`::

    @contract(Kind.OPTIMIZER, requires={"search"})
    def solves_shifted_quadratic(ctx: CheckContext) -> None:
        optimizer = ctx.build()
        ...

Checks for every kind use ``kind=None``. Each check builds its own plugin instance, so checks
are independent and can run in any order.
"""

from __future__ import annotations

import tempfile
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from caster_core.errors import CasterError
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig


class ContractFailure(AssertionError):
    """A plugin broke its contract; the message says how."""


def require(condition: Any, message: str) -> None:
    """Fail the running check with ``message`` unless ``condition`` holds."""
    if not condition:
        raise ContractFailure(message)


def expect_clear_error(call: Callable[[], Any], what: str, *words: str) -> None:
    """Require ``call()`` to raise a caster error or ``ValueError`` whose text (message and
    hint) mentions every one of ``words``; any other exception propagates."""
    try:
        call()
    except (CasterError, ValueError) as exc:
        text = f"{exc} {getattr(exc, 'hint', '')}"
        missing = [word for word in words if word not in text]
        require(not missing, f"{what}: the error does not mention {missing}: {type(exc).__name__}: {exc}")
        return
    raise ContractFailure(f"{what}: no error was raised")


@dataclass
class CheckContext:
    """What a check gets: the spec, the config to build with, and a scratch folder."""

    spec: PluginSpec
    config: PluginConfig
    folder: Path

    def build(self) -> Any:
        """A fresh plugin instance from :attr:`config`."""
        return self.spec.create(self.config)


@dataclass(frozen=True)
class Check:
    """One contract check."""

    name: str
    kind: Kind | None
    function: Callable[[CheckContext], None]
    requires: frozenset[str] = frozenset()
    description: str = ""

    def applies_to(self, spec: PluginSpec) -> bool:
        return (self.kind is None or self.kind == spec.kind) and self.requires <= spec.capabilities


_CHECKS: dict[str, Check] = {}


def contract(kind: Kind | None, *, requires: Iterable[str] = ()) -> Callable[[Callable[[CheckContext], None]], Callable[[CheckContext], None]]:
    """Register the decorated function as a check named ``<kind>.<function name>``."""

    def register(function: Callable[[CheckContext], None]) -> Callable[[CheckContext], None]:
        prefix = kind.value if kind is not None else "common"
        name = f"{prefix}.{function.__name__}"
        doc = (function.__doc__ or "").strip().splitlines()
        _CHECKS[name] = Check(name, kind, function, frozenset(requires), doc[0] if doc else "")
        return function

    return register


def all_checks() -> list[Check]:
    """Every registered check (the built-in suite is imported first)."""
    from caster_core.testing import contracts  # noqa: F401 - importing registers the suite

    return list(_CHECKS.values())


def checks_for(spec: PluginSpec) -> list[Check]:
    """The checks that apply to ``spec``: common ones, its kind's, those its capabilities ask for."""
    return [check for check in all_checks() if check.applies_to(spec)]


@dataclass(frozen=True)
class CheckResult:
    check: str
    passed: bool
    duration_s: float
    message: str = ""
    detail: str = ""


@dataclass(frozen=True)
class CheckReport:
    """The outcome of every applicable check for one plugin."""

    kind: Kind
    name: str
    results: tuple[CheckResult, ...] = field(default_factory=tuple)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results)

    @property
    def failed(self) -> list[CheckResult]:
        return [r for r in self.results if not r.passed]


def run_check(check: Check, spec: PluginSpec, config: PluginConfig | None = None) -> CheckResult:
    """Run one check in a fresh scratch folder; never raises for a plugin's failure."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="caster-check-") as tmp:
        folder = Path(tmp)
        try:
            ctx = CheckContext(spec, config if config is not None else spec.contract_config(folder), folder)
            check.function(ctx)
        except Exception as exc:  # noqa: BLE001 - a check reports any failure
            message = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            return CheckResult(check.name, False, time.perf_counter() - start, message or type(exc).__name__, traceback.format_exc())
    return CheckResult(check.name, True, time.perf_counter() - start)


def check_plugin(
    spec: PluginSpec,
    config: PluginConfig | dict[str, Any] | None = None,
    *,
    select: Iterable[str] | None = None,
    on_result: Callable[[CheckResult], None] | None = None,
) -> CheckReport:
    """Run every applicable check against ``spec`` (the door behind ``caster plugins check``).

    ``config`` overrides the spec's check config; ``select`` keeps checks whose name contains
    one of the given substrings; ``on_result`` is called after each check (progress).
    """
    validated = spec.validate_config(config) if config is not None else None
    chosen = checks_for(spec)
    if select is not None:
        wanted = list(select)
        chosen = [c for c in chosen if any(w in c.name for w in wanted)]
    results = []
    for check in chosen:
        result = run_check(check, spec, validated)
        results.append(result)
        if on_result is not None:
            on_result(result)
    return CheckReport(spec.kind, spec.name, tuple(results))


def parametrize_with_contracts(spec: PluginSpec, config: PluginConfig | dict[str, Any] | None = None) -> Any:
    """A pytest decorator: one test per applicable check, the argument being a callable.

    Use in a plugin's own test file::

        @parametrize_with_contracts(CEM)
        def test_contract(contract):
            contract()
    """
    import pytest

    validated = spec.validate_config(config) if config is not None else None

    def runner(check: Check) -> Callable[[], None]:
        def run() -> None:
            result = run_check(check, spec, validated)
            if not result.passed:
                pytest.fail(f"{check.name}: {result.message}\n{result.detail}", pytrace=False)

        return run

    checks = checks_for(spec)
    return pytest.mark.parametrize("contract", [runner(c) for c in checks], ids=[c.name for c in checks])
