"""The ``llm`` RelationProposer against a real loopback HTTP server (caster_core.testing.chat_server)."""

from __future__ import annotations

import json
import socket
from typing import Any

import pytest

from caster_core.chat import ChatError
from caster_core.errors import CasterError
from caster_core.testing.chat_server import FakeChatEndpoint, request_text
from caster_core.testing.fixtures import tiny_task
from caster_core.types import Relation
from caster_tasks.relations.llm import LLMRelationProposer, parse_relations
from caster_tasks.relations.specs import LLMRelationsConfig
from caster_tasks.relations.testing import fake_relations_answer


def proposer(base_url: str, **fields: Any) -> LLMRelationProposer:
    return LLMRelationProposer(LLMRelationsConfig(base_url=base_url, model="m", timeout_s=5.0, retries=0, **fields))


def test_the_question_carries_the_prompt_objects_sizes_and_roles() -> None:
    with FakeChatEndpoint(fake_relations_answer) as endpoint:
        relations = proposer(endpoint.base_url).propose(tiny_task())
        [body] = endpoint.bodies
    assert relations == (Relation("block", "bowl", ("x", "y", "z")),)
    text = request_text(body)
    assert tiny_task().prompt in text and '"relations"' in text
    lines = {json.loads(line)["name"]: json.loads(line) for line in text.splitlines() if line.startswith('{"name"')}
    assert lines["block"] == {"name": "block", "size_m": [0.05, 0.05, 0.05], "role": "target"}
    assert lines["bowl"]["size_m"] == [0.16, 0.16, 0.04] and lines["mug"]["role"] == "irrelevant"
    assert body["model"] == "m" and body["temperature"] == 0.0 and body["seed"] == 0


def test_an_invalid_answer_is_given_back_once_with_what_is_wrong() -> None:
    answers = iter(['{"relations": [{"target": "cube", "context": "bowl"}]}',
                    '{"relations": [{"target": "block", "context": "bowl", "dimensions": ["x", "y"]}]}'])
    with FakeChatEndpoint(lambda body: next(answers)) as endpoint:
        relations = proposer(endpoint.base_url).propose(tiny_task())
        first, second = endpoint.bodies
    assert relations == (Relation("block", "bowl", ("x", "y")),)
    assert len(first["messages"]) == 1 and len(second["messages"]) == 3
    assert second["messages"][1] == {"role": "assistant", "content": '{"relations": [{"target": "cube", "context": "bowl"}]}'}
    assert "'cube' is not an object of the scene" in second["messages"][2]["content"]


def test_answers_that_stay_invalid_are_a_clear_error() -> None:
    with FakeChatEndpoint(lambda body: "I think the block goes in the bowl.") as endpoint:
        with pytest.raises(CasterError) as info:
            proposer(endpoint.base_url, corrections=1).propose(tiny_task())
        assert endpoint.requests == 2
    assert "invalid after 2 answers: the answer holds no JSON object" in info.value.message and info.value.hint


@pytest.mark.parametrize("text, fragment", [
    ('{"relations": []}', 'no non-empty list "relations"'),
    ('{"relations": [{"target": "block", "context": "block"}]}', "relates 'block' to itself"),
    ('{"relations": [{"target": "block", "context": "table"}]}', "context 'table' is not an object"),
    ('{"relations": [{"target": "block", "dimensions": ["x", "w"]}]}', "dimensions must be distinct items"),
])
def test_parse_relations_says_what_is_wrong(text: str, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        parse_relations(text, tiny_task())


def test_a_fenced_answer_with_a_world_frame_relation_is_read() -> None:
    text = 'Here:\n```json\n{"relations": [{"target": "block", "context": null, "dimensions": ["z"]}]}\n```'
    assert parse_relations(text, tiny_task()) == (Relation("block", None, ("z",)),)


def test_no_server_is_a_clear_error_with_a_hint() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ChatError) as info:
        proposer(f"http://127.0.0.1:{port}/v1").propose(tiny_task())
    assert "relation_proposer 'llm': no usable reply" in info.value.message and "running" in (info.value.hint or "")
