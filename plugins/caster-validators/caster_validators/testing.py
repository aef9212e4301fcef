"""A fake VLM endpoint for the contract checks and tests: no model, only loopback.

:class:`FakeVLMEndpoint` serves ``POST /v1/chat/completions`` on ``127.0.0.1`` at an ephemeral
port from a daemon thread. It answers like an OpenAI-compatible server with a verdict computed
from the request alone, so the same request always gets the same reply: the score is the mean
brightness of the frames sent (image_url parts, or the JPEG frames of a video_url part) mixed
with how many frames there are. It is a stand-in for checks, never a validator of anything.
"""

from __future__ import annotations

import base64
import json
from typing import Any

import cv2
import numpy as np

from caster_core.testing.chat_server import FakeChatEndpoint, shared_endpoint

__all__ = ["FakeVLMEndpoint", "fake_verdict", "frames_of_request", "shared_fake_endpoint"]


def _decode(data_url: str) -> list[np.ndarray]:
    """The images of a ``data:image/jpeg;base64,...`` or ``data:video/jpeg;base64,F1,F2,...`` URL."""
    _, _, payload = data_url.partition(";base64,")
    images = []
    for chunk in payload.split(","):
        image = cv2.imdecode(np.frombuffer(base64.b64decode(chunk), np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError("a frame is not a decodable image")
        images.append(image)
    return images


def frames_of_request(body: dict[str, Any]) -> list[np.ndarray]:
    """Every frame a chat-completions request carries, decoded (BGR ``uint8 (H, W, 3)``)."""
    frames: list[np.ndarray] = []
    for message in body.get("messages", []):
        content = message.get("content")
        if not isinstance(content, list):
            continue
        for part in content:
            kind = part.get("type")
            if kind in ("image_url", "video_url"):
                frames += _decode(part[kind]["url"])
    return frames


def fake_verdict(body: dict[str, Any]) -> dict[str, Any]:
    """The fake model's verdict on a request: brightness and frame count mapped into [0, 1]."""
    frames = frames_of_request(body)
    if not frames:
        return {"score": 0.0, "success": False, "reasons": ["no frames were sent"]}
    brightness = float(np.mean([frame.mean() for frame in frames])) / 255.0
    score = round(0.5 * brightness + 0.5 * min(len(frames), 8) / 8, 4)
    return {
        "score": score,
        "success": score >= 0.75,
        "reasons": [f"{len(frames)} frames, mean brightness {brightness:.3f}"],
    }


class FakeVLMEndpoint(FakeChatEndpoint):
    """The fake VLM: a :class:`~caster_core.testing.chat_server.FakeChatEndpoint` answering
    with :func:`fake_verdict` as JSON, until :meth:`stop` (or process exit)."""

    def __init__(self) -> None:
        super().__init__(lambda body: json.dumps(fake_verdict(body)), name="fake-vlm-endpoint")


def shared_fake_endpoint() -> FakeVLMEndpoint:
    """One fake endpoint per process, started on first use (the contract checks share it)."""
    endpoint = shared_endpoint("fake-vlm-endpoint", FakeVLMEndpoint)
    assert isinstance(endpoint, FakeVLMEndpoint)
    return endpoint
