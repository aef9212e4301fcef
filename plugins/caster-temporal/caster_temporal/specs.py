"""Configs and specs of the ``contact`` and ``vlm`` TemporalSegmenters. Light: imports neither
the implementations nor OpenCV, and opens no connection.

Stage blocks::

    temporal_segmenter: {plugin: contact}
    temporal_segmenter: {plugin: vlm, base_url: "http://127.0.0.1:8000/v1", model: Qwen/Qwen2.5-VL-7B-Instruct}
"""

from __future__ import annotations

import string
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = [
    "CONTACT", "DEFAULT_ENTITY_PROMPT", "DEFAULT_PROPOSAL_PROMPT", "DEFAULT_REFINE_PROMPT", "PROMPT_FIELDS", "VLM",
    "ContactConfig", "GripperSignalsConfig", "VLMTemporalConfig", "check_config",
]


class GripperSignalsConfig(PluginConfig):
    """How the gripper width and the joint torques are read (see ``caster_temporal.signals``)."""

    open_width_m: float | None = Field(default=None, gt=0, description=(
        "The open gripper's width (m); null = the 95th percentile of the demonstration's width."))
    close_margin_m: float = Field(default=0.004, gt=0, description=(
        "The gripper counts as closing once its width is more than this (m) below the open width."))
    open_margin_m: float = Field(default=0.0015, gt=0, description=(
        "...and as open again once its width is back within this (m) of the open width; smaller than "
        "close_margin_m (the hysteresis)."))
    empty_width_m: float = Field(default=0.003, ge=0, description=(
        "A closed stretch whose settled width is at most this (m) held nothing (a missed grasp) and is no skill."))
    min_hold_s: float = Field(default=0.2, ge=0, description="Closed stretches shorter than this (s) are ignored (chatter).")
    settle_tolerance_m: float = Field(default=0.001, gt=0, description=(
        "The width has settled once it stays within this (m) of its held (or open) value..."))
    settle_hold_s: float = Field(default=0.08, ge=0, description="...for this long (s).")
    torque_smoothing_s: float = Field(default=0.1, ge=0, description=(
        "Window (s) of the moving average over the torque scalar (mean |tau| over the arm's joints)."))
    torque_settle_fraction: float = Field(default=0.25, gt=0, le=1, description=(
        "From the width's settling on, the boundary is the first frame whose torque rate is below this "
        "fraction of the action's peak torque rate..."))
    torque_rate_floor_nm_s: float = Field(default=0.05, ge=0, description=(
        "...or below this rate (N m/s) in any case."))
    max_settle_s: float = Field(default=0.3, ge=0, description=(
        "The torque moves a boundary at most this long (s) past the width's settling."))

    @model_validator(mode="after")
    def _hysteresis(self) -> GripperSignalsConfig:
        if self.open_margin_m >= self.close_margin_m:
            raise ValueError(f"open_margin_m ({self.open_margin_m}) must be smaller than close_margin_m "
                             f"({self.close_margin_m}): the gripper must open further than it closed to count as open")
        return self


class ContactConfig(GripperSignalsConfig):
    """Settings of ``contact``: the signal reading plus how grasped objects are named."""

    max_grasp_distance_m: float = Field(default=0.05, gt=0, description=(
        "A grasp names the given movable object whose surface is nearest the TCP, if within this (m); "
        "a grasp of nothing given (farther) gives no pick and no place."))


DEFAULT_PROPOSAL_PROMPT = (
    "The pictures are frames from a camera watching a robot arm with a parallel gripper, one every "
    "{step_s:g} s from {start} to {end} (mm:ss from the start of the demonstration). Below are the robot's "
    "own signals at the same times: the distance between the gripper's fingers (about {open_width_m:.3f} m "
    "open, the width of the object while it holds one, near 0 closed on nothing) and the mean joint torque.\n"
    "{signals}\n"
    "The demonstrated goal: {goal}. The objects:\n{objects}\n"
    "Split this stretch into skills, each one of: {skills}. A pick runs until the fingers have closed on "
    "an object; the place that follows runs until the fingers have opened again after setting it down. "
    "The first pick starts at the beginning of the demonstration, each later pick where the previous place "
    "ended; the arm's retreat after the last release belongs to the last place. A closing on nothing is no "
    "skill. Give times in seconds from the start of the demonstration."
)

DEFAULT_REFINE_PROMPT = (
    "A robot demonstration changes from the skill '{before}' to '{after}' at about {time}. Below are the "
    "robot's signals at full rate around it (mm:ss.ss, the gripper's finger distance and the mean joint "
    "torque):\n{signals}\n"
    "At what time has the gripper action settled (the fingers stopped moving and the torque steadied)?"
)

DEFAULT_ENTITY_PROMPT = (
    "The pictures show a robot arm doing the skill '{skill}' from {start} to {end} (mm:ss). The objects of "
    "the scene, with where each stood at the start:\n{objects}\n{held}"
    "The gripper during the skill:\n{events}\n"
    "Which of the objects does the skill involve? For a pick: the object grasped. For a place: the object "
    "held and the object it is put on, in or against (never the table). The anchor is the object the skill "
    "is done relative to: the grasped object for a pick, the object placed on for a place. Use only the "
    "object names above."
)


PROMPT_FIELDS: dict[str, tuple[str, ...]] = {
    "proposal_prompt": ("start", "end", "step_s", "open_width_m", "signals", "goal", "objects", "skills"),
    "refine_prompt": ("before", "after", "time", "signals"),
    "entity_prompt": ("skill", "start", "end", "objects", "held", "events"),
}
"""The fields each prompt may use."""


class VLMTemporalConfig(GripperSignalsConfig):
    """Where the video-language model is served, how it is asked, and how answers are combined."""

    base_url: str = Field(description=(
        "Base URL of the OpenAI-compatible API, up to and including /v1 (vLLM and SGLang: http://HOST:PORT/v1; "
        "Ollama: http://HOST:11434/v1). Requests go to <base_url>/chat/completions."))
    model: str = Field(min_length=1, description="Model name as the server knows it.")
    api_key_env: str | None = Field(default=None, min_length=1, description=(
        "Name of the environment variable holding the API key (sent as 'Authorization: Bearer'); null = no key."))
    camera: str | None = Field(default=None, min_length=1, description="Camera whose frames are shown; null = the demonstration's first.")
    frames_per_s: float = Field(default=1.0, gt=0, le=10, description="Frames (and signal lines) per second in a proposal.")
    frame_size_px: int = Field(default=448, ge=32, description="Longest side (px) frames are shrunk to before JPEG encoding.")
    jpeg_quality: int = Field(default=85, ge=10, le=100, description="JPEG quality of the frames.")
    window_s: float = Field(default=30.0, gt=0, description="Length (s) of one proposal window; a longer demonstration is split.")
    window_overlap_s: float = Field(default=10.0, ge=0, description="Overlap (s) of consecutive proposal windows; less than window_s.")
    num_samples: int = Field(default=1, ge=1, le=16, description=(
        "Proposals per window (sampling seeds seed, seed+1, ...; useful with temperature > 0)."))
    skill_names: tuple[str, ...] = Field(default=("pick", "place"), min_length=1, description="The skill names a proposal may use.")
    min_segment_s: float = Field(default=0.5, ge=0, description=(
        "After aggregation, runs shorter than this (s) are dropped and same-skill runs this close are joined."))
    cover_clock: bool = Field(default=True, description=(
        "Close the gaps between skills: each starts where the previous one ended, the first at the "
        "demonstration's start, and the last runs to its end (the convention of contact and of the truth)."))
    refine: Literal["signals", "model", "none"] = Field(default="signals", description=(
        "How each boundary is refined: 'signals' snaps it to the nearest settled grasp or release of the "
        "gripper signals (the signal fields above) within refine_window_s; 'model' asks the model again with "
        "the signals at full rate around it; 'none' keeps the proposal's time."))
    refine_window_s: float = Field(default=1.5, gt=0, description="How far (s) on each side of a proposed boundary refinement looks.")
    entity_frames: int = Field(default=6, ge=1, le=32, description="Most frames shown with the entity question of a segment.")
    proposal_prompt: str = Field(default=DEFAULT_PROPOSAL_PROMPT, min_length=1, description=(
        "The proposal question, a format string with {start}, {end} (mm:ss), {step_s}, {open_width_m}, {signals} "
        "(one line 'mm:ss gripper=0.080 m torque=1.23 N m' per frame), {goal}, {objects} (one line per object) "
        "and {skills}; the reply format is appended."))
    refine_prompt: str = Field(default=DEFAULT_REFINE_PROMPT, min_length=1, description=(
        "The refinement question (refine: model), with {before}, {after} (skill names), {time} (mm:ss.ss) and "
        "{signals} (full-rate lines); the reply format is appended."))
    entity_prompt: str = Field(default=DEFAULT_ENTITY_PROMPT, min_length=1, description=(
        "The entity question per segment, with {skill}, {start}, {end}, {objects} (name, description, start "
        "position), {held} (what the previous pick took, or nothing) and {events} (the gripper's closings and "
        "openings with the TCP position); the reply format is appended."))
    temperature: float = Field(default=0.0, ge=0.0, le=2.0, description="Sampling temperature; 0 = greedy.")
    seed: int = Field(default=0, ge=0, description="Sampling seed sent with the first request of each kind, for servers that honour it.")
    max_tokens: int = Field(default=512, ge=16, description="Most tokens of a reply.")
    json_response_format: bool = Field(default=False, description=(
        "Send response_format {type: json_object} (servers that support it constrain the reply to JSON)."))
    corrections: int = Field(default=1, ge=0, le=3, description=(
        "How many times an invalid answer is given back to the model with what is wrong, asking again."))
    answers_dir: str | None = Field(default=None, min_length=1, description=(
        "Folder where answers are kept and reused (the same request is answered from it without asking); "
        "null = the run's answers folder when a pipeline run opens one, else none."))
    timeout_s: float = Field(default=120.0, gt=0, description="Seconds to wait for one reply.")
    retries: int = Field(default=2, ge=0, le=10, description="Extra tries after a failed request (connection, timeout, 429, 5xx).")
    retry_delay_s: float = Field(default=1.0, ge=0, description="Wait before the first retry (doubled after each).")

    @field_validator("base_url")
    @classmethod
    def _http_url(cls, value: str) -> str:
        if not value.startswith(("http://", "https://")) or len(value.split("://", 1)[1].strip("/")) == 0:
            raise ValueError(f"base_url {value!r} must be an http:// or https:// URL such as 'http://127.0.0.1:8000/v1'")
        return value.rstrip("/")

    @field_validator("proposal_prompt", "refine_prompt", "entity_prompt")
    @classmethod
    def _known_fields(cls, value: str, info: Any) -> str:
        allowed = PROMPT_FIELDS[info.field_name]
        try:
            used = {name for _, name, _, _ in string.Formatter().parse(value) if name is not None}
        except ValueError as exc:
            raise ValueError(f"not a valid format string ({exc}); write {{{{ and }}}} for literal braces") from None
        unknown = sorted(used - set(allowed))
        if unknown:
            raise ValueError(f"unknown fields {unknown}; the prompt may use {', '.join('{' + f + '}' for f in allowed)}")
        return value

    @model_validator(mode="after")
    def _windows(self) -> VLMTemporalConfig:
        if self.window_overlap_s >= self.window_s:
            raise ValueError(f"window_overlap_s ({self.window_overlap_s}) must be less than window_s ({self.window_s})")
        if len(set(self.skill_names)) != len(self.skill_names):
            raise ValueError(f"skill_names must be distinct, got {list(self.skill_names)}")
        return self


def check_config(folder: Path) -> dict[str, Any]:
    """The contract checks' config for ``vlm``: the shared fake model on loopback
    (:mod:`caster_temporal.testing`), never a real one."""
    from caster_temporal.testing import shared_fake_vlm

    return {"base_url": shared_fake_vlm().base_url, "model": "fake-vlm", "timeout_s": 10.0, "retries": 0, "retry_delay_s": 0.0}


CONTACT = PluginSpec(
    kind=Kind.TEMPORAL_SEGMENTER,
    name="contact",
    factory="caster_temporal.contact:ContactSegmenter",
    config=ContactConfig,
    summary="Skills from the gripper width (hysteresis) and joint torque; objects from the scene's shapes. No model.",
    install_hint="pip install -e plugins/caster-temporal",
)

VLM = PluginSpec(
    kind=Kind.TEMPORAL_SEGMENTER,
    name="vlm",
    factory="caster_temporal.vlm:VLMTemporalSegmenter",
    config=VLMTemporalConfig,
    summary="Skills and their objects from a video-language model (OpenAI-compatible endpoint), boundaries refined on the signals.",
    install_hint="pip install -e plugins/caster-temporal",
    check_config=check_config,
)
