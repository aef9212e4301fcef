"""The paper suite passes the task-suite contract, the mug tree the domain contract."""

from __future__ import annotations

from caster_core.testing import parametrize_with_contracts
from caster_tasks.relations.specs import LLM
from caster_tasks.specs import MUG_TREE, PAPER


@parametrize_with_contracts(PAPER)
def test_paper_contract(contract) -> None:
    contract()


@parametrize_with_contracts(MUG_TREE)
def test_mug_tree_contract(contract) -> None:
    contract()


@parametrize_with_contracts(LLM)
def test_llm_relations_contract(contract) -> None:
    contract()
