"""Testing tools for caster plugins: the contract suite, fakes and tiny fixtures.

Third-party plugins run the same suite as first-party ones::

    from caster_core.testing import parametrize_with_contracts
    from my_plugin.specs import MY_OPTIMIZER

    @parametrize_with_contracts(MY_OPTIMIZER)
    def test_contract(contract):
        contract()

Fakes (:mod:`caster_core.testing.fakes`) are named as fakes and exist only for tests.
"""

from caster_core.testing.contracts import (
    CheckContext,
    CheckReport,
    ContractFailure,
    check_plugin,
    checks_for,
    contract,
    parametrize_with_contracts,
    require,
)

__all__ = [
    "CheckContext",
    "CheckReport",
    "ContractFailure",
    "check_plugin",
    "checks_for",
    "contract",
    "parametrize_with_contracts",
    "require",
]
