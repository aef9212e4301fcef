"""A fake language model for the ``llm`` proposer's checks: a
:class:`~caster_core.testing.chat_server.FakeChatEndpoint` whose answer is read off the question
alone (each target relative to the first context object, else the first object relative to the
world frame, in x, y, z), so the same question always gets the same answer. Never a model."""

from __future__ import annotations

import json
from typing import Any

from caster_core.testing.chat_server import FakeChatEndpoint, request_text, shared_endpoint

__all__ = ["fake_relations_answer", "shared_fake_llm"]


def fake_relations_answer(body: dict[str, Any]) -> str:
    """The fake model's answer to a request of the ``llm`` proposer."""
    objects = []
    for line in request_text(body).splitlines():
        line = line.strip()
        if line.startswith("{") and '"name"' in line:
            try:
                objects.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    if not objects:
        raise ValueError("the question lists no objects")
    targets = [o["name"] for o in objects if o.get("role") == "target"] or [objects[0]["name"]]
    contexts = [o["name"] for o in objects if o.get("role") == "context"]
    context = contexts[0] if contexts else None
    return json.dumps({"relations": [{"target": t, "context": context, "dimensions": ["x", "y", "z"]} for t in targets]})


def shared_fake_llm() -> FakeChatEndpoint:
    """One fake model per process, started on first use (the contract checks share it)."""
    return shared_endpoint("fake-llm-endpoint", lambda: FakeChatEndpoint(fake_relations_answer, name="fake-llm-endpoint"))
