"""The contract suite against ``vlm``, pointed by the spec's check_config at the fake endpoint."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_validators.specs import VLM


@parametrize_with_contracts(VLM)
def test_contract(contract) -> None:
    contract()
