"""caster_core.chat: answers are kept by request and reused, over real loopback HTTP."""

from __future__ import annotations

import json
from pathlib import Path

from caster_core.chat import ChatClient, answers_in, reply_content
from caster_core.testing.chat_server import FakeChatEndpoint


def text_of(payload: object) -> str:
    return reply_content(payload)[0]


def test_an_answer_is_kept_in_the_folder_and_reused_for_the_same_request(tmp_path: Path) -> None:
    replies = iter(["first", "second", "third"])
    with FakeChatEndpoint(lambda body: next(replies)) as endpoint:
        client = ChatClient("test", endpoint.base_url, retries=0)
        body = {"model": "m", "temperature": 0.0, "messages": [{"role": "user", "content": "hi"}]}
        assert client.ask(body, text_of) == "first"  # no folder open: nothing kept
        with answers_in(tmp_path / "answers"):
            assert client.ask(body, text_of) == "second"
            assert client.ask(body, text_of) == "second"  # from the file: the server is not asked
            other = {**body, "temperature": 0.7}
            assert client.ask(other, text_of) == "third"
        assert endpoint.requests == 3
    [first, second] = sorted((tmp_path / "answers").glob("*.json"), key=lambda p: json.loads(p.read_text())["temperature"])
    kept = json.loads(first.read_text())
    assert kept["model"] == "m" and kept["temperature"] == 0.0 and text_of(kept["response"]) == "second"


def test_an_answer_that_does_not_parse_is_not_kept(tmp_path: Path) -> None:
    replies = iter(["not json", '{"ok": true}'])

    def parse(payload: object) -> dict:
        value = json.loads(text_of(payload))
        if not isinstance(value, dict):
            raise ValueError("not an object")
        return value

    with FakeChatEndpoint(lambda body: next(replies)) as endpoint, answers_in(tmp_path):
        client = ChatClient("test", endpoint.base_url, retries=1, retry_delay_s=0.0)
        assert client.ask({"model": "m", "messages": []}, parse) == {"ok": True}
        assert endpoint.requests == 2
    [kept] = tmp_path.glob("*.json")
    assert text_of(json.loads(kept.read_text())["response"]) == '{"ok": true}'
