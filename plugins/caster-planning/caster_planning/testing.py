"""A fake skeleton model for the ``vlm`` proposer's checks and tests: a
:class:`~caster_core.testing.chat_server.FakeChatEndpoint` whose answer is read off the
conversation alone, so the same request always gets the same reply. Never a model.

From the first user message (the default prompt) it reads the goal, the skill calls, how many
skeletons are asked and the failed prefixes, and answers the skeletons
:class:`~caster_planning.enumerate.EnumerateProposer` gives for them; in a follow-up it leaves
out the skeletons its earlier answers gave and gives as many as the last message asks for.
"""

from __future__ import annotations

import json
import re
from typing import Any

from caster_core.planning import PlanningProblem, Skeleton, SkillCall
from caster_core.testing.chat_server import FakeChatEndpoint, shared_endpoint
from caster_planning.enumerate import EnumerateProposer
from caster_planning.vlm import FAILED_HEADER

__all__ = ["FakeSkeletonModel", "fake_skeleton_answer", "message_text", "shared_fake_skeleton_model"]

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\[[A-Za-z0-9_,\s]+\]")
_UP_TO = re.compile(r"up to (\d+)")


def message_text(message: dict[str, Any]) -> str:
    """A message's text (its text parts joined by newlines)."""
    content = message.get("content")
    if isinstance(content, str):
        return content
    return "\n".join(part.get("text", "") for part in content or [] if isinstance(part, dict) and part.get("type") == "text")


def _failed(text: str) -> tuple[Skeleton, ...]:
    lines = text.splitlines()
    if FAILED_HEADER not in lines:
        return ()
    out = []
    for line in lines[lines.index(FAILED_HEADER) + 1:]:
        if not line.startswith("- "):
            break
        out.append(tuple(SkillCall.parse(k) for k in line[2:].split(" -> ")))
    return tuple(out)


def fake_skeleton_answer(body: dict[str, Any]) -> str:
    """The fake model's answer to a request of the ``vlm`` proposer (module docstring)."""
    messages = body["messages"]
    users = [message_text(m) for m in messages if m.get("role") == "user"]
    first = users[0]
    goal = next((line.split(":", 1)[1].strip() for line in first.splitlines() if line.startswith("The goal:")), None)
    if goal is None:
        raise ValueError("the question states no goal")
    calls = [line.strip() for line in first.splitlines() if _KEY.fullmatch(line.strip())]
    asked = _UP_TO.findall(users[-1])
    if not calls or not asked:
        raise ValueError("the question lists no skill calls or no number of skeletons")
    problem = PlanningProblem.of(goal, calls)
    given: list[Skeleton] = []
    for message in messages:
        if message.get("role") == "assistant":
            for keys in json.loads(message_text(message))["skeletons"]:
                given.append(tuple(SkillCall.parse(k) for k in keys))
    limit = int(asked[-1])
    found = EnumerateProposer().propose(problem, _failed(first), limit + len(given))
    answer = [s for s in found if s not in given][:limit]
    return json.dumps({"skeletons": [[c.key for c in s] for s in answer]})


class FakeSkeletonModel(FakeChatEndpoint):
    """The fake endpoint answering with :func:`fake_skeleton_answer`, until :meth:`stop`."""

    def __init__(self) -> None:
        super().__init__(fake_skeleton_answer, name="fake-skeleton-model")


def shared_fake_skeleton_model() -> FakeChatEndpoint:
    """One fake model per process, started on first use (the contract checks share it)."""
    return shared_endpoint("fake-skeleton-model", FakeSkeletonModel)
