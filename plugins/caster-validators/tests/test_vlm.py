"""The ``vlm`` client against a scripted chat-completions server on loopback: replies it must
accept, replies and failures it must retry, errors it must raise, and the request it sends."""

from __future__ import annotations

import base64
import json
import socket
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np
import pytest

from caster_core.errors import BadInputError, CasterError
from caster_core.testing.fixtures import tiny_observation, tiny_task
from caster_core.types import Verdict, Video
from caster_validators.specs import VLM, VLMConfig, check_config
from caster_validators.testing import FakeVLMEndpoint, shared_fake_endpoint
from caster_validators.vlm import VLMError, VLMRequestRejected, VLMValidator, extract_json_object, sample_indices

GOOD = {"score": 0.9, "success": True, "reasons": ["the cube is on the plate"]}


def completion(content: str, finish_reason: str = "stop") -> dict[str, Any]:
    return {"choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish_reason}]}


class Scripted(ThreadingHTTPServer):
    """Answers each POST with the next step of ``script`` (the last step repeats); records bodies."""

    daemon_threads = True

    def __init__(self) -> None:
        super().__init__(("127.0.0.1", 0), ScriptedHandler)
        self.script: list[tuple[str, Any]] = []
        self.bodies: list[dict[str, Any]] = []
        self.headers_seen: list[dict[str, str]] = []
        self.lock = threading.Lock()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/v1"

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client that gave up (the timeout test) breaks the pipe; anything else is reported."""
        if not isinstance(sys.exc_info()[1], ConnectionError):
            super().handle_error(request, client_address)

    def next_step(self, body: dict[str, Any], headers: dict[str, str]) -> tuple[str, Any]:
        with self.lock:
            self.bodies.append(body)
            self.headers_seen.append(headers)
            index = min(len(self.bodies) - 1, len(self.script) - 1)
            return self.script[index]


class ScriptedHandler(BaseHTTPRequestHandler):
    server: Scripted

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
        pass

    def do_POST(self) -> None:  # noqa: N802
        assert self.path == "/v1/chat/completions"
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        step, value = self.server.next_step(body, dict(self.headers))
        if step == "sleep":
            time.sleep(value)
            step, value = "reply", completion(json.dumps(GOOD))
        if step == "truncate":  # promise a long body, send part of it, close the connection
            data = json.dumps(completion(json.dumps(GOOD))).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data[: len(data) // 2])
            self.wfile.flush()
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        status, payload = (200, value) if step == "reply" else value
        data = (payload if isinstance(payload, str) else json.dumps(payload)).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)


@pytest.fixture
def server() -> Iterator[Scripted]:
    srv = Scripted()
    thread = threading.Thread(target=srv.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    yield srv
    srv.shutdown()
    srv.server_close()
    thread.join(timeout=5)


def video(num_frames: int = 10, width: int = 64, height: int = 48) -> Video:
    frames = np.zeros((num_frames, height, width, 3), np.uint8)
    for t in range(num_frames):
        frames[t, :, :, 0] = 20 * t  # red ramps with time, so each frame differs
        frames[t, 10:20, 5 + 3 * t: 15 + 3 * t] = 255
    return Video(frames=frames, fps=12.0)


def validator(base_url: str, **overrides: Any) -> VLMValidator:
    config = {"base_url": base_url, "model": "test-vl", "num_frames": 4, "frame_size_px": 32,
              "timeout_s": 2.0, "retries": 2, "retry_delay_s": 0.01} | overrides
    return VLM.create(config)


def test_good_reply(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps(GOOD)))]
    verdict = validator(server.base_url).validate(video(), tiny_task(), tiny_observation())
    assert verdict == Verdict(0.9, True, ("the cube is on the plate", "score 0.900 >= threshold 0.75"))
    assert len(server.bodies) == 1


def test_below_threshold_fails_and_notes_disagreement(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps({"score": 0.6, "success": True, "reasons": []})))]
    verdict = validator(server.base_url).validate(video(), tiny_task(), tiny_observation())
    assert verdict.score == 0.6 and not verdict.passed
    assert verdict.reasons == ("score 0.600 < threshold 0.75", "the model said success=true")


def test_fenced_reply_amid_text(server: Scripted) -> None:
    text = "Here is my verdict:\n```json\n" + json.dumps(GOOD, indent=2) + "\n```\nHope that helps {not json}."
    server.script = [("reply", completion(text))]
    verdict = validator(server.base_url).validate(video(), tiny_task(), tiny_observation())
    assert verdict.score == 0.9 and verdict.passed


def test_malformed_json_then_good_is_retried(server: Scripted) -> None:
    server.script = [("reply", completion('{"score": 0.9, "success": tru')), ("reply", completion(json.dumps(GOOD)))]
    verdict = validator(server.base_url).validate(video(), tiny_task(), tiny_observation())
    assert verdict.score == 0.9
    assert len(server.bodies) == 2
    assert server.bodies[0] == server.bodies[1]


def test_truncated_reply_is_retried_then_fails_clearly(server: Scripted) -> None:
    server.script = [("truncate", None)]
    with pytest.raises(VLMError) as info:
        validator(server.base_url, retries=1).validate(video(), tiny_task(), tiny_observation())
    assert len(server.bodies) == 2
    assert "truncated" in info.value.message or "connection" in info.value.message
    assert server.base_url in info.value.hint


def test_truncated_then_good(server: Scripted) -> None:
    server.script = [("truncate", None), ("reply", completion(json.dumps(GOOD)))]
    assert validator(server.base_url).validate(video(), tiny_task(), tiny_observation()).score == 0.9


def test_score_outside_unit_interval_is_rejected(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps({"score": 7, "success": True, "reasons": ["very"]})))]
    with pytest.raises(VLMError) as info:
        validator(server.base_url, retries=1).validate(video(), tiny_task(), tiny_observation())
    assert "score" in info.value.message and "malformed" in info.value.message
    assert "max_tokens" in info.value.hint and server.base_url in info.value.hint
    assert len(server.bodies) == 2


def test_http_500_then_success(server: Scripted) -> None:
    server.script = [("status", (500, {"error": {"message": "engine overloaded"}})),
                     ("status", (429, {"error": {"message": "slow down"}})),
                     ("reply", completion(json.dumps(GOOD)))]
    assert validator(server.base_url).validate(video(), tiny_task(), tiny_observation()).passed
    assert len(server.bodies) == 3


def test_http_500_every_time_fails_after_retries(server: Scripted) -> None:
    server.script = [("status", (503, "service unavailable"))]
    with pytest.raises(VLMError, match="after 3 tries.*HTTP 503: service unavailable"):
        validator(server.base_url).validate(video(), tiny_task(), tiny_observation())
    assert len(server.bodies) == 3


def test_http_400_fails_at_once_with_the_servers_message(server: Scripted) -> None:
    server.script = [("status", (400, {"error": {"message": "model 'test-vl' does not support video_url"}}))]
    with pytest.raises(VLMRequestRejected) as info:
        validator(server.base_url, media="video").validate(video(), tiny_task(), tiny_observation())
    assert len(server.bodies) == 1
    assert "HTTP 400" in info.value.message and "does not support video_url" in info.value.message
    assert "media" in info.value.hint and info.value.exit_code == 2


def test_timeout_is_retried_then_fails_clearly(server: Scripted) -> None:
    server.script = [("sleep", 0.6)]
    start = time.perf_counter()
    with pytest.raises(VLMError) as info:
        validator(server.base_url, timeout_s=0.15, retries=1).validate(video(), tiny_task(), tiny_observation())
    assert time.perf_counter() - start < 0.6 * 2
    assert "timed out" in info.value.message and "timeout_s" in info.value.hint
    assert len(server.bodies) == 2


def test_connection_refused_fails_clearly_after_retries() -> None:
    with socket.socket() as bound:  # bound but not listening: connecting is refused
        bound.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{bound.getsockname()[1]}/v1"
        start = time.perf_counter()
        with pytest.raises(VLMError) as info:
            validator(url, retries=2, retry_delay_s=0.05).validate(video(), tiny_task(), tiny_observation())
        waited = time.perf_counter() - start
    assert isinstance(info.value, CasterError) and not isinstance(info.value, VLMRequestRejected)
    assert "after 3 tries" in info.value.message and "cannot connect" in info.value.message
    assert url in info.value.hint and "base_url" in info.value.hint
    assert waited >= 0.05 + 0.1  # backoff: 0.05 then 0.1


def decode(url: str, prefix: str) -> list[np.ndarray]:
    assert url.startswith(prefix)
    images = [cv2.imdecode(np.frombuffer(base64.b64decode(c), np.uint8), cv2.IMREAD_COLOR) for c in url[len(prefix):].split(",")]
    assert all(image is not None for image in images)
    return images


def test_request_body_structure(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps(GOOD)))]
    task = tiny_task()
    validator(server.base_url, seed=7, max_tokens=99, json_response_format=True).validate(video(), task, tiny_observation())
    body = server.bodies[0]
    assert body["model"] == "test-vl" and body["temperature"] == 0.0 and body["seed"] == 7
    assert body["max_tokens"] == 99 and body["response_format"] == {"type": "json_object"}
    (message,) = body["messages"]
    assert message["role"] == "user"
    images = [p for p in message["content"] if p["type"] == "image_url"]
    texts = [p["text"] for p in message["content"] if p["type"] == "text"]
    assert len(images) == 4 and len(texts) == 1
    assert task.prompt in texts[0] and '"score"' in texts[0] and '"reasons"' in texts[0]
    decoded = [decode(p["image_url"]["url"], "data:image/jpeg;base64,")[0] for p in images]
    assert all(image.shape == (24, 32, 3) for image in decoded)  # 64x48 shrunk to longest side 32
    # frames 0, 3, 6, 9 (first and last included): the red channel ramps 0, 60, 120, 180
    red = [float(image[..., 2].mean()) for image in decoded]
    assert red == pytest.approx([0, 60, 120, 180], abs=12)
    assert server.headers_seen[0].get("Authorization") is None


def test_no_response_format_unless_asked_and_api_key_from_env(server: Scripted, monkeypatch: pytest.MonkeyPatch) -> None:
    server.script = [("reply", completion(json.dumps(GOOD)))]
    monkeypatch.setenv("CASTER_TEST_VLM_KEY", "sekret")
    validator(server.base_url, api_key_env="CASTER_TEST_VLM_KEY").validate(video(), tiny_task(), tiny_observation())
    assert "response_format" not in server.bodies[0]
    assert server.headers_seen[0]["Authorization"] == "Bearer sekret"
    monkeypatch.delenv("CASTER_TEST_VLM_KEY")
    with pytest.raises(BadInputError, match="CASTER_TEST_VLM_KEY"):
        validator(server.base_url, api_key_env="CASTER_TEST_VLM_KEY")


def test_video_mode_sends_one_video_url_part(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps(GOOD)))]
    validator(server.base_url, media="video", num_frames=3).validate(video(), tiny_task(), tiny_observation())
    parts = server.bodies[0]["messages"][0]["content"]
    assert [p["type"] for p in parts] == ["video_url", "text"]
    frames = decode(parts[0]["video_url"]["url"], "data:video/jpeg;base64,")
    assert len(frames) == 3 and all(f.shape == (24, 32, 3) for f in frames)


def test_deterministic_requests_and_verdicts(server: Scripted) -> None:
    server.script = [("reply", completion(json.dumps(GOOD)))]
    a = validator(server.base_url)
    verdicts = [a.validate(video(), tiny_task(), tiny_observation()), a.validate(video(), tiny_task(), tiny_observation()),
                validator(server.base_url).validate(video(), tiny_task(), tiny_observation())]
    assert verdicts[0] == verdicts[1] == verdicts[2]
    assert server.bodies[0] == server.bodies[1] == server.bodies[2]
    validator(server.base_url, seed=1).validate(video(), tiny_task(), tiny_observation())
    assert server.bodies[3]["seed"] == 1 and server.bodies[3] != server.bodies[0]


def test_sampling_includes_first_and_last() -> None:
    assert sample_indices(121, 8)[0] == 0 and sample_indices(121, 8)[-1] == 120
    assert len(set(sample_indices(121, 8))) == 8
    assert sample_indices(3, 8) == [0, 1, 2]
    assert sample_indices(5, 1) == [0]


def test_extract_first_json_object() -> None:
    assert extract_json_object('noise {"a": [1, {"b": 2}]} {"c": 3}') == {"a": [1, {"b": 2}]}
    assert extract_json_object("{broken {\"x\": 1}") == {"x": 1}
    assert extract_json_object("no object here [1, 2]") is None


@pytest.mark.parametrize("field, value, words", [
    ("base_url", "127.0.0.1:8000/v1", "http://"),
    ("prompt_template", "Is it done?", "{task}"),
    ("prompt_template", "Task {task} in {place}", "no other"),
    ("threshold", 1.5, "threshold"),
    ("media", "audio", "media"),
])
def test_config_rejects_bad_values(field: str, value: Any, words: str) -> None:
    with pytest.raises(CasterError) as info:
        VLM.validate_config({"base_url": "http://127.0.0.1:8000/v1", "model": "m", field: value})
    assert words in str(info.value)


def test_base_url_trailing_slash_is_dropped() -> None:
    config = VLMConfig(base_url="http://127.0.0.1:8000/v1/", model="m")
    assert VLMValidator(config).url == "http://127.0.0.1:8000/v1/chat/completions"


def test_check_config_points_at_a_daemon_fake_endpoint_on_loopback(tmp_path) -> None:
    config = VLM.validate_config(check_config(tmp_path))
    endpoint = shared_fake_endpoint()
    assert config.base_url == endpoint.base_url and config.base_url.startswith("http://127.0.0.1:")
    assert endpoint._thread.daemon and endpoint._server.server_address[1] != 0
    assert check_config(tmp_path) == check_config(tmp_path)  # one shared endpoint


def test_fake_endpoint_scores_from_the_request() -> None:
    with FakeVLMEndpoint() as endpoint:
        dark, bright = video(), Video(frames=np.full((10, 48, 64, 3), 230, np.uint8), fps=12.0)
        judge = validator(endpoint.base_url)
        low, high = judge.validate(dark, tiny_task(), tiny_observation()), judge.validate(bright, tiny_task(), tiny_observation())
        fewer = validator(endpoint.base_url, num_frames=1).validate(bright, tiny_task(), tiny_observation())
        assert endpoint.requests == 3
    assert low.score < high.score and fewer.score < high.score
    assert high.reasons[0].startswith("4 frames")
