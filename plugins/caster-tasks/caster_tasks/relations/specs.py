"""The ``llm`` RelationProposer's config and spec. Light: opens no connection.

Pipeline stage block::

    relation_proposer: {plugin: llm, base_url: "http://127.0.0.1:11434/v1", model: qwen2.5:7b-instruct}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["DEFAULT_PROMPT", "LLM", "LLMRelationsConfig", "check_config"]

DEFAULT_PROMPT = (
    "A robot arm will do this task on a table: \"{task}\".\n"
    "The scene's objects, with their sizes in metres (x, y, z extent) and the roles the task file gives, are:\n"
    "{scene}\n"
    "Say which relations between objects the robot must reproduce from videos of a person doing the task: "
    "for each, the object that moves (target), the object its pose is measured against (context, or null "
    "for the table's world frame), and which parts of the relative pose matter (dimensions, a subset of "
    "\"x\", \"y\", \"z\", \"rotation\"). Use only the object names above."
)

REPLY_FORMAT = (
    "Answer with only a JSON object of this form and nothing else: "
    '{"relations": [{"target": "<object name>", "context": "<object name or null>", '
    '"dimensions": ["x", "y", "z"]}]}'
)


class LLMRelationsConfig(PluginConfig):
    """Where the language model is served and how it is asked."""

    base_url: str = Field(description=(
        "Base URL of the OpenAI-compatible API, up to and including /v1 (vLLM and SGLang: "
        "http://HOST:PORT/v1; Ollama: http://HOST:11434/v1). The proposer POSTs to <base_url>/chat/completions."))
    model: str = Field(min_length=1, description="Model name as the server knows it.")
    api_key_env: str | None = Field(default=None, min_length=1, description=(
        "Name of the environment variable holding the API key (sent as 'Authorization: Bearer'); null = no key."))
    prompt_template: str = Field(default=DEFAULT_PROMPT, min_length=1, description=(
        "The question, a Python format string with the fields {task} (the prompt) and {scene} (one JSON "
        "line per object); the reply format is always appended."))
    temperature: float = Field(default=0.0, ge=0.0, le=2.0, description="Sampling temperature; 0 = greedy.")
    seed: int = Field(default=0, ge=0, description="Sampling seed sent with the request, for servers that honour it.")
    max_tokens: int = Field(default=512, ge=16, description="Most tokens of the reply.")
    json_response_format: bool = Field(default=False, description=(
        "Send response_format {type: json_object} (servers that support it constrain the reply to JSON)."))
    corrections: int = Field(default=1, ge=0, le=3, description=(
        "How many times an invalid answer (unknown names, no relation, bad JSON) is given back to the "
        "model with what is wrong, asking again."))
    timeout_s: float = Field(default=120.0, gt=0, description="Seconds to wait for one reply.")
    retries: int = Field(default=2, ge=0, le=10, description="Extra tries after a failed request (connection, timeout, 429, 5xx).")
    retry_delay_s: float = Field(default=1.0, ge=0, description="Wait before the first retry (doubled after each).")


def check_config(folder: Path) -> dict[str, Any]:
    """The contract checks' config: a fake model on loopback (:mod:`caster_tasks.relations.testing`)."""
    from caster_tasks.relations.testing import shared_fake_llm

    return {"base_url": shared_fake_llm().base_url, "model": "fake-llm", "timeout_s": 10.0, "retries": 1, "retry_delay_s": 0.01}


LLM = PluginSpec(
    kind=Kind.RELATION_PROPOSER,
    name="llm",
    factory="caster_tasks.relations.llm:LLMRelationProposer",
    config=LLMRelationsConfig,
    summary="Asks a language model (OpenAI-compatible endpoint) which object relations the task needs.",
    install_hint="pip install -e plugins/caster-tasks",
    check_config=check_config,
)
