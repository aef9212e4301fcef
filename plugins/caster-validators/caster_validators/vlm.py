"""The ``vlm`` Validator: asks a vision-language model whether a video shows the task done.

The client speaks the OpenAI chat-completions API with the standard library (``urllib`` and
``json``), so it works with vLLM, SGLang, Ollama or any compatible server. One request per
video: sampled frames as JPEG data URLs, the task prompt, and the reply format. The reply must
hold a JSON object ``{"score": number in [0, 1], "success": bool, "reasons": [str, ...]}``,
possibly inside a ```json fence or other text; the first JSON object in it is taken.
"""

from __future__ import annotations

import base64
import http.client
import json
import os
import socket
import time
import urllib.error
import urllib.request
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from caster_core.errors import BadInputError, CasterError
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


class VLMError(CasterError):
    """The VLM endpoint could not give a usable verdict (unreachable, timed out, bad replies)."""

    default_hint = "check that the server at base_url is running and serves the configured model"


class VLMRequestRejected(VLMError):
    """The server refused the request (HTTP 4xx other than 429): a config problem, not retried."""

    exit_code = 2


class ModelVerdict(BaseModel):
    """The JSON object the model must reply with."""

    model_config = ConfigDict(extra="ignore", strict=False)

    score: float = Field(ge=0.0, le=1.0, allow_inf_nan=False)
    success: bool
    reasons: list[str] = Field(default_factory=list)


class _Retryable(Exception):
    """One try failed in a way worth trying again; the message says how."""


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


def extract_json_object(text: str) -> dict[str, Any] | None:
    """The first JSON object in ``text`` (bare, inside a ```json fence, or amid prose), or None."""
    decoder = json.JSONDecoder()
    start = text.find("{")
    while start != -1:
        try:
            found, _ = decoder.raw_decode(text, start)
        except json.JSONDecodeError:
            found = None
        if isinstance(found, dict):
            return found
        start = text.find("{", start + 1)
    return None


def parse_reply(payload: Any) -> ModelVerdict:
    """The model's verdict from a chat-completions response; raises ``ValueError`` saying what is wrong."""
    try:
        choice = payload["choices"][0]
        content = choice["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise ValueError("the response has no choices[0].message.content") from None
    if isinstance(content, list):  # some servers return content parts
        content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
    if not isinstance(content, str) or not content.strip():
        raise ValueError("the model's reply is empty")
    found = extract_json_object(content)
    if found is None:
        cut = " (cut off at max_tokens)" if choice.get("finish_reason") == "length" else ""
        raise ValueError(f"the model's reply holds no JSON object{cut}: {content[:120]!r}")
    try:
        return ModelVerdict.model_validate(found)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(reply)"
        raise ValueError(f"the model's verdict is invalid: {where}: {first['msg']} (got {found!r})") from None


def _server_message(error: urllib.error.HTTPError) -> str:
    """The error text a server sent with an HTTP error (OpenAI style ``{"error": {"message"}}`` or plain)."""
    try:
        raw = error.read().decode("utf-8", "replace")
    except (OSError, http.client.HTTPException):
        raw = ""
    try:
        data = json.loads(raw)
    except json.JSONDecodeError:
        return raw.strip()[:300] or str(error.reason)
    if isinstance(data, dict):
        inner = data.get("error", data)
        if isinstance(inner, dict) and "message" in inner:
            return str(inner["message"])[:300]
        if isinstance(inner, str):
            return inner[:300]
        if "detail" in data:
            return str(data["detail"])[:300]
    return raw.strip()[:300]


class VLMValidator:
    """Scores a video with a vision-language model; ``passed`` when ``score >= threshold``."""

    def __init__(self, config: VLMConfig) -> None:
        self.config = config
        self.url = config.base_url + "/chat/completions"
        self._key: str | None = None
        if config.api_key_env is not None:
            key = os.environ.get(config.api_key_env)
            if not key:
                raise BadInputError(
                    f"validator 'vlm': the environment variable {config.api_key_env} (api_key_env) is not set",
                    f"export {config.api_key_env}=<key>, or set api_key_env: null for a server without a key",
                )
            self._key = key

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        """Ask the model once (retrying failed tries) and map its reply to a :class:`Verdict`.
        The model sees only the video's frames; ``observation`` is not sent."""
        body = json.dumps(build_request(self.config, video, task)).encode("utf-8")
        verdict = self._ask(body)
        threshold = self.config.threshold
        passed = verdict.score >= threshold
        reasons = [str(r) for r in verdict.reasons]
        reasons.append(f"score {verdict.score:.3f} {'>=' if passed else '<'} threshold {threshold}")
        if verdict.success != passed:
            reasons.append(f"the model said success={str(verdict.success).lower()}")
        return Verdict(score=float(verdict.score), passed=bool(passed), reasons=tuple(reasons))

    def _ask(self, body: bytes) -> ModelVerdict:
        config = self.config
        tries = config.retries + 1
        last = ""
        for attempt in range(tries):
            if attempt:
                time.sleep(config.retry_delay_s * 2 ** (attempt - 1))
            try:
                return parse_reply(self._post(body))
            except _Retryable as exc:
                last = str(exc)
            except ValueError as exc:
                last = f"malformed reply: {exc}"
        raise VLMError(
            f"validator 'vlm': no usable reply from {self.url} after {tries} tries; last: {last}",
            self._hint(last),
        )

    def _hint(self, last: str) -> str:
        base = self.config.base_url
        if last.startswith("malformed"):
            return (f"the model at {base} did not answer with the JSON verdict: raise max_tokens, "
                    "set json_response_format: true if the server supports it, or adjust prompt_template")
        if "timed out" in last:
            return f"the server at {base} is slow or stuck: raise timeout_s (now {self.config.timeout_s}) or retries"
        if "HTTP" in last:
            return f"the server at {base} keeps failing: check its log, or raise retries / retry_delay_s"
        return f"is the server at {base} running? start it or change base_url"

    def _post(self, body: bytes) -> Any:
        """One try: POST ``body`` and return the decoded JSON response."""
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._key is not None:
            headers["Authorization"] = f"Bearer {self._key}"
        request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(request, timeout=self.config.timeout_s) as response:
                raw = response.read()
        except urllib.error.HTTPError as exc:
            message = _server_message(exc)
            if exc.code == 429 or exc.code >= 500:
                raise _Retryable(f"HTTP {exc.code}: {message}") from None
            raise VLMRequestRejected(
                f"validator 'vlm': {self.url} refused the request: HTTP {exc.code}: {message}",
                self._rejected_hint(exc.code),
            ) from None
        except urllib.error.URLError as exc:
            reason = exc.reason
            if isinstance(reason, (TimeoutError, socket.timeout)):
                raise _Retryable(f"timed out after {self.config.timeout_s} s") from None
            raise _Retryable(f"cannot connect: {reason}") from None
        except (TimeoutError, socket.timeout):
            raise _Retryable(f"timed out after {self.config.timeout_s} s") from None
        except http.client.IncompleteRead as exc:
            raise _Retryable(f"truncated reply: the connection closed after {len(exc.partial)} bytes") from None
        except (http.client.HTTPException, ConnectionError, OSError) as exc:
            raise _Retryable(f"connection failed: {type(exc).__name__}: {exc}") from None
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"the response body is not JSON ({exc})") from None

    def _rejected_hint(self, code: int) -> str:
        base = self.config.base_url
        if code in (401, 403):
            return f"the server at {base} wants a key: put it in an environment variable and name it in api_key_env"
        if code == 404:
            return f"check base_url (it should end in /v1) and model '{self.config.model}'"
        return (f"check model '{self.config.model}' and media '{self.config.media}' (not every server at {base} "
                "takes video_url), or lower num_frames / frame_size_px")
