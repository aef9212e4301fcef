"""The paper suite passes the task-suite contract."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_tasks.relations.specs import LLM
from caster_tasks.specs import PAPER


@parametrize_with_contracts(PAPER)
def test_paper_contract(contract) -> None:
    contract()


@parametrize_with_contracts(LLM)
def test_llm_relations_contract(contract) -> None:
    contract()
