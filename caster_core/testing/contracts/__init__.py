"""The contract suite: importing this package registers every built-in check."""

from caster_core.testing.contracts import common, executor, optimizer, video_generator  # noqa: F401
from caster_core.testing.contracts.base import (
    Check,
    CheckContext,
    CheckReport,
    CheckResult,
    ContractFailure,
    all_checks,
    check_plugin,
    checks_for,
    contract,
    parametrize_with_contracts,
    require,
)

__all__ = [
    "Check",
    "CheckContext",
    "CheckReport",
    "CheckResult",
    "ContractFailure",
    "all_checks",
    "check_plugin",
    "checks_for",
    "contract",
    "parametrize_with_contracts",
    "require",
]
