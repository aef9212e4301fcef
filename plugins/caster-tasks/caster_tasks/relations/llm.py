"""The ``llm`` RelationProposer: asks a language model which relations a task needs.

One conversation per task over an OpenAI-compatible endpoint (:mod:`caster_core.chat`). The
question holds the task's prompt and one JSON line per scene object (its name, its size: the
extent of its box in ``W`` at its initial pose, in metres, and its role when the task file gives
one). The reply must hold ``{"relations": [{"target", "context", "dimensions"}, ...]}``. An
answer that names an object the scene lacks, gives no relation, or is no JSON object is given
back to the model with what is wrong, ``corrections`` times; then it is an error.
"""

from __future__ import annotations

import json
from typing import Any

from caster_core.chat import ChatClient, extract_json_object, reply_content
from caster_core.errors import CasterError
from caster_core.scene import initial_poses
from caster_core.shapes import object_aabb
from caster_core.specs import TaskSpec
from caster_core.types import DIMENSIONS, Relation
from caster_tasks.relations.specs import REPLY_FORMAT, LLMRelationsConfig

__all__ = ["LLMRelationProposer", "parse_relations", "scene_lines"]


def scene_lines(task: TaskSpec) -> str:
    """One JSON object per line for each scene object: ``name``, ``size_m`` and, when the task
    gives it, ``role`` (``target``, ``context`` or ``irrelevant``)."""
    poses = initial_poses(task.scene)
    roles = {**{n: "irrelevant" for n in task.irrelevant}, **{n: "context" for n in task.context},
             **{n: "target" for n in task.targets}}
    lines = []
    for obj in task.scene.objects:
        low, high = object_aabb(obj, poses[obj.name])
        entry: dict[str, Any] = {"name": obj.name, "size_m": [round(float(v), 3) for v in high - low]}
        if obj.name in roles:
            entry["role"] = roles[obj.name]
        lines.append(json.dumps(entry))
    return "\n".join(lines)


def parse_relations(text: str, task: TaskSpec) -> tuple[Relation, ...]:
    """The relations in a reply, checked against the scene; ``ValueError`` says what is wrong."""
    found = extract_json_object(text)
    if found is None:
        raise ValueError("the answer holds no JSON object")
    items = found.get("relations")
    if not isinstance(items, list) or not items:
        raise ValueError('the JSON object has no non-empty list "relations"')
    names = set(task.scene.object_names())
    relations = []
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f"relations[{k}] is not an object")
        target, context = item.get("target"), item.get("context")
        dimensions = item.get("dimensions", list(DIMENSIONS))
        if target not in names:
            raise ValueError(f"relations[{k}].target {target!r} is not an object of the scene; the objects are {sorted(names)}")
        if context is not None and context not in names:
            raise ValueError(f"relations[{k}].context {context!r} is not an object of the scene (or null); the objects are {sorted(names)}")
        if context == target:
            raise ValueError(f"relations[{k}] relates {target!r} to itself")
        if not isinstance(dimensions, list) or not dimensions or any(d not in DIMENSIONS for d in dimensions) \
                or len(set(dimensions)) != len(dimensions):
            raise ValueError(f"relations[{k}].dimensions must be distinct items of {list(DIMENSIONS)}, got {dimensions!r}")
        relations.append(Relation(str(target), None if context is None else str(context), tuple(dimensions)))
    return tuple(dict.fromkeys(relations))


class LLMRelationProposer:
    """Relations from a language model's answer (module docstring); deterministic when the
    server is (temperature 0, a fixed seed)."""

    def __init__(self, config: LLMRelationsConfig) -> None:
        self.config = config
        self._client = ChatClient(
            "relation_proposer 'llm'", config.base_url, api_key_env=config.api_key_env, timeout_s=config.timeout_s,
            retries=config.retries, retry_delay_s=config.retry_delay_s,
        )

    def question(self, task: TaskSpec) -> str:
        """The first user message for ``task``."""
        return self.config.prompt_template.format(task=task.prompt, scene=scene_lines(task)) + "\n\n" + REPLY_FORMAT

    def propose(self, task: TaskSpec) -> tuple[Relation, ...]:
        messages: list[dict[str, Any]] = [{"role": "user", "content": self.question(task)}]
        problem = ""
        for _ in range(self.config.corrections + 1):
            text = self._client.ask(self._body(messages), lambda payload: reply_content(payload)[0])
            try:
                return parse_relations(text, task)
            except ValueError as exc:
                problem = str(exc)
            messages += [{"role": "assistant", "content": text},
                         {"role": "user", "content": f"That answer cannot be used: {problem}. Answer again. {REPLY_FORMAT}"}]
        raise CasterError(
            f"relation_proposer 'llm': the model's relations for '{task.name}' are invalid after "
            f"{self.config.corrections + 1} answers: {problem}",
            "try another model, raise corrections, or write the relations into the task file",
        )

    def _body(self, messages: list[dict[str, Any]]) -> dict[str, Any]:
        config = self.config
        body: dict[str, Any] = {"model": config.model, "messages": messages, "temperature": config.temperature,
                                "seed": config.seed, "max_tokens": config.max_tokens, "stream": False}
        if config.json_response_format:
            body["response_format"] = {"type": "json_object"}
        return body
