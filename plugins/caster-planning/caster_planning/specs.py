"""Configs and specs of the SkeletonProposers ``enumerate`` and ``vlm`` and the Planner
``stack_dfs``. Light: imports nothing heavy and opens no connection.

Stage blocks::

    skeleton_proposer: {plugin: enumerate, max_extra_calls: 1}
    skeleton_proposer: {plugin: vlm, base_url: "http://127.0.0.1:8000/v1", model: Qwen/Qwen2.5-VL-7B-Instruct}
"""

from __future__ import annotations

import math
import string
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["DEFAULT_SKELETON_PROMPT", "DEFAULT_SKILL_DESCRIPTIONS", "ENUMERATE", "STACK_DFS", "VLM", "EnumerateConfig", "StackDfsConfig",
           "VLMProposerConfig", "vlm_check_config"]


class EnumerateConfig(PluginConfig):
    """How far ``enumerate`` looks beyond the goal's own skills."""

    max_extra_calls: int = Field(default=1, ge=0, le=4, description=(
        "Most skill calls a skeleton may add that touch no goal object (opening a door before a pick); "
        "skeletons with fewer come first."))


ENUMERATE = PluginSpec(
    kind=Kind.SKELETON_PROPOSER,
    name="enumerate",
    factory="caster_planning.enumerate:EnumerateProposer",
    config=EnumerateConfig,
    summary="Orderings of the learned skills over the goal's entities, shortest first, skeletons that repeat a failed prefix pruned. No model.",
    install_hint="pip install -e plugins/caster-planning",
)


DEFAULT_SKILL_DESCRIPTIONS: dict[str, str] = {
    "pick": "grasps the object and lifts it off whatever it rests on",
    "place": "puts the held object on, in or onto the anchor (hangs a mug on a peg, sets a block in a tray)",
    "open": "opens a door or drawer of the anchor (the robot must not be holding anything)",
    "close": "closes a door or drawer of the anchor (the robot must not be holding anything)",
    "push": "pushes the object along the table towards the anchor",
    "pour": "tilts the held container over the anchor so that its contents pour out",
    "insert": "inserts the held object into the anchor",
    "stack": "puts the held object on top of the anchor",
}
"""What the ``vlm`` proposer tells the model a skill does, by skill name (``skill_descriptions``
adds to and overrides these)."""

DEFAULT_SKELETON_PROMPT = (
    "A robot arm reaches goals by chaining learned skills. A skill call names the skill and the scene entities it acts on, "
    "the entity it acts relative to (its anchor) last: pick[mug] picks the mug up, place[mug,peg] puts the held mug on the peg.\n"
    "\n"
    "The learned skills:\n{skills}\n"
    "\n"
    "The scene's entities:\n{entities}\n"
    "\n"
    "The goal: {goal}\n"
    "Each goal atom verb(object, target) is reached by a skill call on the object and the target; a target written ? "
    "may be any entity a skill can put the object on. Calls on the object alone (a pick) usually come right before it, "
    "and other calls (opening a door) may be needed first.\n"
    "\n"
    "The skill calls the robot can make in this scene, one per line:\n{calls}\n"
    "\n"
    "Propose up to {limit} skill skeletons that reach the whole goal, the most likely to succeed first. A skeleton is the "
    "ordered list of skill calls the robot runs, each call copied exactly from the list above; skeletons differ in order "
    "or in their calls."
)
"""The ``vlm`` proposer's question (fields: ``PROMPT_FIELDS``); the reply format, and the
failed prefixes when there are any, are always appended."""

PROMPT_FIELDS = ("skills", "entities", "goal", "calls", "limit")


class VLMProposerConfig(PluginConfig):
    """Where the (vision-)language model is served, what it is shown, and how often it is asked."""

    base_url: str | None = Field(default=None, description=(
        "Base URL of the OpenAI-compatible API, up to and including /v1 (vLLM and SGLang: http://HOST:PORT/v1; "
        "Ollama: http://HOST:11434/v1); requests go to <base_url>/chat/completions. Required: null (the default) "
        "connects nowhere and building the proposer says so."))
    model: str | None = Field(default=None, min_length=1, description="Model name as the server knows it. Required.")
    api_key_env: str | None = Field(default=None, min_length=1, description=(
        "Name of the environment variable holding the API key (sent as 'Authorization: Bearer'); null = no key."))
    skill_descriptions: dict[str, str] = Field(default_factory=dict, description=(
        "What each skill does, by skill name, in words for the model; added to (and overriding) the built-in "
        "descriptions of pick, place, open, close, push, pour, insert and stack."))
    skill_videos: dict[str, str] | None = Field(default=None, description=(
        "A demonstration of a skill, by skill name: a video file (mp4, ...) or a folder of frame images; "
        "key_frames of each are shown to the model as JPEG images. null = none."))
    skill_video_dir: str | None = Field(default=None, min_length=1, description=(
        "A folder of demonstrations: skill NAME's is NAME.mp4 or a folder NAME/ of frame images in it (skills "
        "without one are shown without images); skill_videos takes precedence. null = none."))
    key_frames: int = Field(default=4, ge=1, le=16, description=(
        "Frames shown per skill video, spread evenly over it, first and last included."))
    frame_size_px: int = Field(default=336, ge=16, le=2048, description="Longest side (px) a key frame is shrunk to.")
    jpeg_quality: int = Field(default=85, ge=10, le=100, description="JPEG quality of the key frames.")
    prompt_template: str = Field(default=DEFAULT_SKELETON_PROMPT, min_length=1, description=(
        "The question, a format string with {skills} (one line per skill: name, description, an example call), "
        "{entities} (one line per entity with its description), {goal}, {calls} (one skill call per line) and "
        "{limit}; the reply format and the failed prefixes are always appended."))
    follow_ups: int = Field(default=1, ge=0, le=4, description=(
        "How many more times the model is asked, in the same conversation, when its answers leave fewer than limit "
        "usable skeletons; each follow-up lists the skeletons taken, those rejected and why, and the failed prefixes."))
    temperature: float = Field(default=0.0, ge=0.0, le=2.0, description="Sampling temperature; 0 = greedy.")
    seed: int = Field(default=0, ge=0, description="Sampling seed sent with every request, for servers that honour it.")
    max_tokens: int = Field(default=1024, ge=16, description="Most tokens of a reply.")
    json_response_format: bool = Field(default=False, description=(
        "Send response_format {type: json_object} (servers that support it constrain the reply to JSON)."))
    answers_dir: str | None = Field(default=None, min_length=1, description=(
        "Folder where answers are kept and reused (the same request is answered from it without asking); "
        "null = the run's answers folder when a pipeline run opens one, else none."))
    timeout_s: float = Field(default=120.0, gt=0, description="Seconds to wait for one reply.")
    retries: int = Field(default=2, ge=0, le=10, description=(
        "Extra tries after a failed request (connection, timeout, 429, 5xx) or a reply without the JSON object."))
    retry_delay_s: float = Field(default=1.0, ge=0, description="Wait before the first retry (doubled after each).")

    @field_validator("base_url")
    @classmethod
    def _http_url(cls, value: str | None) -> str | None:
        if value is None:
            return None
        if not value.startswith(("http://", "https://")) or len(value.split("://", 1)[1].strip("/")) == 0:
            raise ValueError(f"base_url {value!r} must be an http:// or https:// URL such as 'http://127.0.0.1:8000/v1'")
        return value.rstrip("/")

    @field_validator("prompt_template")
    @classmethod
    def _known_fields(cls, value: str) -> str:
        try:
            used = {name for _, name, _, _ in string.Formatter().parse(value) if name is not None}
        except ValueError as exc:
            raise ValueError(f"not a valid format string ({exc}); write {{{{ and }}}} for literal braces") from None
        unknown = sorted(used - set(PROMPT_FIELDS))
        if unknown:
            raise ValueError(f"unknown fields {unknown}; the prompt may use {', '.join('{' + f + '}' for f in PROMPT_FIELDS)}")
        if "calls" not in used:
            raise ValueError("the prompt must list the skill calls: use {calls}")
        return value

    @field_validator("timeout_s", "retry_delay_s")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("must be finite")
        return value


def vlm_check_config(folder: Path) -> dict[str, Any]:
    """The contract checks' config for ``vlm``: the shared fake model on loopback
    (:mod:`caster_planning.testing`), never a real one."""
    from caster_planning.testing import shared_fake_skeleton_model

    return {"base_url": shared_fake_skeleton_model().base_url, "model": "fake-skeletons", "timeout_s": 10.0, "retries": 0,
            "retry_delay_s": 0.0}


VLM = PluginSpec(
    kind=Kind.SKELETON_PROPOSER,
    name="vlm",
    factory="caster_planning.vlm:VLMSkeletonProposer",
    config=VLMProposerConfig,
    summary=("Asks a (vision-)language model on an OpenAI-compatible endpoint for ranked skeletons (the skills with "
             "descriptions and optional demonstration key frames, the entities, the goal); answers checked and kept."),
    install_hint="pip install -e plugins/caster-planning",
    check_config=vlm_check_config,
)

class StackDfsConfig(PluginConfig):
    """How hard ``stack_dfs`` searches and what counts as a collision."""

    samples_per_skill: int = Field(default=8, ge=1, le=256, description="M: trajectories (and effects) sampled per skill expansion.")
    max_expansions: int = Field(default=8, ge=1, description="Most node expansions per skeleton before it counts as failed.")
    max_skeletons: int = Field(default=16, ge=1, description="Most skeletons asked of the proposer.")
    max_total_expansions: int = Field(default=48, ge=1, description=(
        "Most node expansions computed over all skeletons (one a skeleton shares with an earlier is free); then the search ends with the best partial plan (a count, not a clock, "
        "so that the plan does not depend on the machine)."))
    collision_distance_m: float = Field(default=0.005, gt=0.0, le=0.05, description=(
        "A predicted entity's point this close to another entity's point touches it."))
    collision_min_points: int = Field(default=5, ge=1, description="Touching points that make a collision (fewer are noise).")
    collision_allowance_m: float = Field(default=0.02, ge=0.0, le=0.05, description=(
        "A predicted effect's collision counts only if shifting the moved entities' points this far along any axis does not undo "
        "it (the predicted place is off by about this much); 0: every contact counts."))
    transit_margin_m: float = Field(default=0.01, ge=0.0, le=0.1, description="Clearance the transit keeps from the scene's points and the table.")
    use_effects: bool = Field(default=True, description=(
        "Predict each skill's effect with the effect model; off (the ablation without effect model): entities stay where "
        "the first pictures show them."))
    keep_unmoved: bool = Field(default=True, description=(
        "An entity that most demonstrations of a skill left where it was (the skill table's 'moved' share under 0.5) is predicted "
        "to stay, whatever the effect model says; off: the model's prediction for every entity."))
    sample_order: Literal["drawn", "consensus"] = Field(default="drawn", description=(
        "Which passing sample is tried first: in the order drawn, or the most typical (end pose and predicted effect closest "
        "to the other samples')."))
    sweep_margin_m: float | None = Field(default=0.0, ge=-0.02, le=0.1, description=(
        "Clearance a sampled trajectory's arm must keep from the entities the skill does not act on (the collision spheres "
        "are already 1-2 cm larger than the links: negative lets them sink that far into the points); null: not checked."))
    sweep_predicted_allowance_m: float = Field(default=0.02, ge=0.0, le=0.03, description=(
        "How much less clearance the sweep check asks of an entity that only a predicted effect put where it is (a hung mug): "
        "the effect model's points are off by about this much, so the arm may sink this far into the spheres' margin of them."))

    @model_validator(mode="after")
    def _sweep_within_the_spheres(self) -> StackDfsConfig:
        if self.sweep_margin_m is not None and self.sweep_margin_m - self.sweep_predicted_allowance_m < -0.03:
            raise ValueError(f"sweep_margin_m - sweep_predicted_allowance_m = {self.sweep_margin_m - self.sweep_predicted_allowance_m:.3f} m "
                             "sinks deeper than -0.03 m, about the smallest collision sphere's radius")
        return self


STACK_DFS = PluginSpec(
    kind=Kind.PLANNER,
    name="stack_dfs",
    factory="caster_planning.stack_dfs:StackDfsPlanner",
    config=StackDfsConfig,
    capabilities=frozenset({"effect_checks"}),
    summary="Depth-first search over skeletons with M sampled trajectories per skill, transit, predicted effects, collision rejection and backtracking.",
    install_hint="pip install -e plugins/caster-planning",
)
