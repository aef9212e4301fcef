"""The ``vlm`` Validator: asks a vision-language model whether a video shows the task done.

The client speaks the OpenAI chat-completions API with the standard library (``urllib`` and
``json``), so it works with vLLM, SGLang, Ollama or any compatible server. One request per
video: sampled frames as JPEG data URLs, the task prompt, and the reply format. The reply must
hold a JSON object ``{"score": number in [0, 1], "success": bool, "reasons": [str, ...]}``,
possibly inside a ```json fence or other text; the first JSON object in it is taken.
"""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from caster_core.chat import ChatClient, ChatError, ChatRequestRejected, extract_json_object, reply_content
from caster_core.specs import TaskSpec
from caster_core.types import Observation, Verdict, Video
from caster_validators.specs import VLMConfig

__all__ = [
    "REPLY_FORMAT", "ModelVerdict", "VLMError", "VLMRequestRejected", "VLMValidator",
    "build_request", "encode_jpeg", "extract_json_object", "parse_reply", "sample_indices",
]

REPLY_FORMAT = (
    "Answer with only a JSON object of this form and nothing else: "
    '{"score": <number from 0 to 1, how sure you are that the task is done>, '
    '"success": <true or false>, "reasons": [<short strings saying why>]}'
)


VLMError = ChatError
"""The VLM endpoint could not give a usable verdict (unreachable, timed out, bad replies)."""

VLMRequestRejected = ChatRequestRejected
"""The server refused the request (HTTP 4xx other than 429): a config problem, not retried."""


class ModelVerdict(BaseModel):
    """The JSON object the model must reply with."""

    model_config = ConfigDict(extra="ignore", strict=False)

    score: float = Field(ge=0.0, le=1.0, allow_inf_nan=False)
    success: bool
    reasons: list[str] = Field(default_factory=list)


def sample_indices(num_video_frames: int, num_frames: int) -> list[int]:
    """``num_frames`` indices spread evenly over the video, first and last included (all if fewer)."""
    if num_video_frames <= num_frames:
        return list(range(num_video_frames))
    if num_frames == 1:
        return [0]
    return [int(i) for i in np.round(np.linspace(0, num_video_frames - 1, num_frames)).astype(int)]


def encode_jpeg(frame: NDArray[np.uint8], longest_side_px: int, quality: int) -> bytes:
    """An RGB frame as JPEG bytes, shrunk (keeping its aspect) so its longest side is at most ``longest_side_px``."""
    height, width = frame.shape[:2]
    scale = longest_side_px / max(height, width)
    if scale < 1.0:
        size = (max(1, round(width * scale)), max(1, round(height * scale)))
        frame = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise VLMError(f"could not JPEG-encode a frame of shape {frame.shape}", "check the video's frames")
    return data.tobytes()


def build_request(config: VLMConfig, video: Video, task: TaskSpec) -> dict[str, Any]:
    """The chat-completions request body for ``video`` and ``task``."""
    frames = [
        base64.b64encode(encode_jpeg(video.frames[i], config.frame_size_px, config.jpeg_quality)).decode("ascii")
        for i in sample_indices(video.num_frames, config.num_frames)
    ]
    text = config.prompt_template.format(task=task.prompt) + "\n\n" + REPLY_FORMAT
    if config.media == "images":
        media: list[dict[str, Any]] = [
            {"type": "image_url", "image_url": {"url": f"data:image/jpeg;base64,{frame}"}} for frame in frames
        ]
    else:
        media = [{"type": "video_url", "video_url": {"url": "data:video/jpeg;base64," + ",".join(frames)}}]
    body: dict[str, Any] = {
        "model": config.model,
        "messages": [{"role": "user", "content": [*media, {"type": "text", "text": text}]}],
        "temperature": config.temperature,
        "seed": config.seed,
        "max_tokens": config.max_tokens,
        "stream": False,
    }
    if config.json_response_format:
        body["response_format"] = {"type": "json_object"}
    return body


def parse_reply(payload: Any) -> ModelVerdict:
    """The model's verdict from a chat-completions response; raises ``ValueError`` saying what is wrong."""
    content, finish_reason = reply_content(payload)
    found = extract_json_object(content)
    if found is None:
        cut = " (cut off at max_tokens)" if finish_reason == "length" else ""
        raise ValueError(f"the model's reply holds no JSON object{cut}: {content[:120]!r}")
    try:
        return ModelVerdict.model_validate(found)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(reply)"
        raise ValueError(f"the model's verdict is invalid: {where}: {first['msg']} (got {found!r})") from None


class VLMValidator:
    """Scores a video with a vision-language model; ``passed`` when ``score >= threshold``."""

    def __init__(self, config: VLMConfig) -> None:
        self.config = config
        self._client = ChatClient(
            "validator 'vlm'", config.base_url, api_key_env=config.api_key_env, timeout_s=config.timeout_s,
            retries=config.retries, retry_delay_s=config.retry_delay_s, rejected_hint=self._rejected_hint,
            malformed_hint=(f"the model at {config.base_url} did not answer with the JSON verdict: raise max_tokens, "
                            "set json_response_format: true if the server supports it, or adjust prompt_template"),
        )
        self.url = self._client.url

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        """Ask the model once (retrying failed tries) and map its reply to a :class:`Verdict`.
        The model sees only the video's frames; ``observation`` is not sent."""
        verdict = self._client.ask(build_request(self.config, video, task), parse_reply)
        threshold = self.config.threshold
        passed = verdict.score >= threshold
        reasons = [str(r) for r in verdict.reasons]
        reasons.append(f"score {verdict.score:.3f} {'>=' if passed else '<'} threshold {threshold}")
        if verdict.success != passed:
            reasons.append(f"the model said success={str(verdict.success).lower()}")
        return Verdict(score=float(verdict.score), passed=bool(passed), reasons=tuple(reasons))

    def _rejected_hint(self, code: int) -> str:
        base = self.config.base_url
        if code in (401, 403):
            return f"the server at {base} wants a key: put it in an environment variable and name it in api_key_env"
        if code == 404:
            return f"check base_url (it should end in /v1) and model '{self.config.model}'"
        return (f"check model '{self.config.model}' and media '{self.config.media}' (not every server at {base} "
                "takes video_url), or lower num_frames / frame_size_px")
