"""The paper suite passes the task-suite contract."""

from __future__ import annotations

from caster_tasks.specs import PAPER

from caster_core.testing import parametrize_with_contracts


@parametrize_with_contracts(PAPER)
def test_paper_contract(contract) -> None:
    contract()
