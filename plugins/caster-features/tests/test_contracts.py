"""The contract suite for the three plugins of caster-features."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_features.specs import CASTER, MIMIC, TASK


@parametrize_with_contracts(CASTER)
def test_caster_contract(contract) -> None:
    contract()


@parametrize_with_contracts(MIMIC)
def test_mimic_contract(contract) -> None:
    contract()


@parametrize_with_contracts(TASK)
def test_task_contract(contract) -> None:
    contract()
