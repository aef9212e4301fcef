"""caster-temporal's plugins pass the TemporalSegmenter contract suite."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_temporal.specs import CONTACT, VLM


@parametrize_with_contracts(CONTACT)
def test_contact_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


@parametrize_with_contracts(VLM)  # its check_config: the shared fake model on loopback
def test_vlm_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()
