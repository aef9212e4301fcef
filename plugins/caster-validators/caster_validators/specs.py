"""Configs and specs of the ``vlm`` and ``predicate`` Validators. Light: imports no OpenCV,
builds no tracker and opens no connection.

Pipeline stage blocks::

    validator: {plugin: vlm, base_url: "http://127.0.0.1:8000/v1", model: Qwen/Qwen2.5-VL-7B-Instruct}
    validator: {plugin: predicate, tracker: rigid_flow}
"""

from __future__ import annotations

import math
import string
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["DEFAULT_PROMPT", "VLMConfig", "VLM", "check_config", "PredicateConfig", "PREDICATE"]

DEFAULT_PROMPT = (
    "These are frames, in time order, of a video of a robot manipulation scene. "
    "The task is: \"{task}\". Judge whether the video shows the task completed successfully and "
    "physically plausibly: objects keep their shape, do not teleport, appear or vanish, and move "
    "only when something moves them."
)


class VLMConfig(PluginConfig):
    """Where the vision-language model is served, how frames are sent, and how its verdict is read."""

    base_url: str = Field(
        description=(
            "Base URL of the OpenAI-compatible API, up to and including /v1 "
            "(vLLM and SGLang: http://HOST:PORT/v1; Ollama: http://HOST:11434/v1). "
            "The validator POSTs to <base_url>/chat/completions."
        ),
    )
    model: str = Field(min_length=1, description="Model name as the server knows it (the request's 'model').")
    api_key_env: str | None = Field(
        default=None,
        min_length=1,
        description=(
            "Name of the environment variable that holds the API key (sent as 'Authorization: Bearer'); "
            "null = send no key. The key itself never goes in the config."
        ),
    )
    num_frames: int = Field(
        default=8, ge=1, le=64,
        description="Frames sampled evenly from the video, first and last included (all frames if the video has fewer).",
    )
    frame_size_px: int = Field(
        default=448, ge=16, le=4096,
        description="Longest side (px) of each frame sent; larger frames are shrunk keeping their aspect, smaller ones sent as they are.",
    )
    jpeg_quality: int = Field(default=85, ge=1, le=100, description="JPEG quality (1-100) of the frames sent.")
    media: Literal["images", "video"] = Field(
        default="images",
        description=(
            "'images': one image_url part per frame (data:image/jpeg;base64; every OpenAI-compatible "
            "server); 'video': one video_url part holding the JPEG frames (data:video/jpeg;base64,F1,F2,...; vLLM)."
        ),
    )
    prompt_template: str = Field(
        default=DEFAULT_PROMPT,
        min_length=1,
        description=(
            "The question, a Python format string with the field {task} (the task's prompt). "
            "The reply format (a JSON object with score, success, reasons) is always appended."
        ),
    )
    temperature: float = Field(default=0.0, ge=0.0, le=2.0, description="Sampling temperature; 0 = greedy (deterministic).")
    seed: int = Field(default=0, ge=0, description="Sampling seed sent with the request, for servers that honour it.")
    threshold: float = Field(
        default=0.75, ge=0.0, le=1.0, description="A video passes when the model's score is at least this (0.75 as in the paper)."
    )
    json_response_format: bool = Field(
        default=False,
        description="Send response_format {\"type\": \"json_object\"} (set it when the server supports JSON mode).",
    )
    max_tokens: int = Field(default=512, ge=16, description="Most tokens the model may write in its reply.")
    timeout_s: float = Field(default=120.0, gt=0, description="Seconds to wait for one reply before it counts as a failed try.")
    retries: int = Field(
        default=3, ge=0, le=20,
        description="Further tries after a timeout, connection error, HTTP 429/5xx or a malformed or truncated reply.",
    )
    retry_delay_s: float = Field(
        default=1.0, ge=0.0, description="Wait (s) before the first retry; it doubles before each further one."
    )

    @field_validator("base_url")
    @classmethod
    def _http_url(cls, value: str) -> str:
        if not value.startswith(("http://", "https://")) or len(value.split("://", 1)[1].strip("/")) == 0:
            raise ValueError(f"base_url {value!r} must be an http:// or https:// URL such as 'http://127.0.0.1:8000/v1'")
        return value.rstrip("/")

    @field_validator("prompt_template")
    @classmethod
    def _uses_task(cls, value: str) -> str:
        try:
            fields = {name for _, name, _, _ in string.Formatter().parse(value) if name is not None}
        except ValueError as exc:
            raise ValueError(f"prompt_template is not a valid format string ({exc}); use {{task}} for the task prompt") from None
        if fields != {"task"}:
            raise ValueError("prompt_template must use the field {task} and no other (write {{ and }} for literal braces)")
        try:
            value.format(task="t")
        except (ValueError, KeyError, IndexError, AttributeError) as exc:
            raise ValueError(f"prompt_template is not a valid format string ({exc}); use {{task}} for the task prompt") from None
        return value

    @field_validator("timeout_s", "retry_delay_s")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("must be finite")
        return value


def check_config(folder: Path) -> dict[str, Any]:
    """The contract checks' config: a fake VLM endpoint on loopback (see :mod:`caster_validators.testing`)."""
    from caster_validators.testing import shared_fake_endpoint

    return {
        "base_url": shared_fake_endpoint().base_url,
        "model": "fake-vlm",
        "num_frames": 4,
        "frame_size_px": 64,
        "timeout_s": 10.0,
        "retries": 1,
        "retry_delay_s": 0.01,
    }


VLM = PluginSpec(
    kind=Kind.VALIDATOR,
    name="vlm",
    factory="caster_validators.vlm:VLMValidator",
    config=VLMConfig,
    summary="Asks a vision-language model on an OpenAI-compatible server (vLLM, SGLang, Ollama) to score the video.",
    install_hint="pip install -e plugins/caster-validators",
    check_config="caster_validators.specs:check_config",
)


class PredicateConfig(PluginConfig):
    """Which tracker recovers the objects' motion, and how the task's success predicate is read on it."""

    tracker: str = Field(default="rigid_flow", min_length=1, description="Tracker plugin (by name) that recovers the objects' motion.")
    tracker_config: dict[str, Any] = Field(
        default_factory=dict, description="That tracker's config (its own fields, validated by the tracker)."
    )
    window_s: float = Field(
        default=0.5, ge=0.0,
        description=(
            "The predicate is judged with the motion held still at each frame of the video's last window_s seconds "
            "(at least the last frame); the score is the share of those frames at which it holds."
        ),
    )
    threshold: float = Field(default=0.5, ge=0.0, le=1.0, description="A video passes when its score is at least this.")
    min_confidence: float = Field(
        default=0.3, ge=0.0, le=1.0,
        description="Frames whose track confidence is below this hold the object's last trusted pose (its scene pose before the first).",
    )
    slack_m: float = Field(
        default=0.06, ge=0.0,
        description=(
            "Every length tolerance of the predicate grows by this (m): a video shows the goal even when the object "
            "floats or sinks a few cm (the scripted 'typical' profile floats objects 5 cm, sinks them 2 cm)."
        ),
    )
    slack_deg: float = Field(
        default=10.0, ge=0.0, le=90.0, description="Every angle tolerance (and hinge range) of the predicate grows by this (deg)."
    )
    see_particles: bool = Field(
        default=True,
        description=(
            "With video depth, particle groups visible in the judging window are placed where the video shows them "
            "(their colour's pixels lifted to 3-D, shared among the containers' cavities), over the pouring rule."
        ),
    )
    spill_tilt_deg: float = Field(
        default=70.0, gt=0.0, lt=180.0,
        description=(
            "Kinematic pouring: particles ride in their container until its axis tilts this far from vertical (deg), "
            "then drop straight down from its lowest rim point."
        ),
    )


PREDICATE = PluginSpec(
    kind=Kind.VALIDATOR,
    name="predicate",
    factory="caster_validators.predicate:PredicateValidator",
    config=PredicateConfig,
    summary="Tracks the objects in the video and applies the task's success predicate to their motion (a kinematic replay).",
    install_hint="pip install -e plugins/caster-validators (and a tracker, e.g. pip install -e plugins/caster-vision)",
)
