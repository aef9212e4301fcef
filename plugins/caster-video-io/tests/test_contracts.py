"""The contract suite against ``files``; the spec's check_config writes the videos it reads."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_video_io.specs import FILES


@parametrize_with_contracts(FILES)
def test_contract(contract) -> None:
    contract()
