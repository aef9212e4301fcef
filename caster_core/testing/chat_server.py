"""A fake OpenAI-compatible chat endpoint on loopback, for the checks and tests of model plugins.

:class:`FakeChatEndpoint` serves ``POST /v1/chat/completions`` on ``127.0.0.1`` at an ephemeral
port from a daemon thread, over real HTTP, so a plugin's client is tested as it talks to vLLM or
Ollama. What the fake model says is ``answer(request body)``, a function the test or the
plugin's check gives; it answers 404 on other paths and 400 when ``answer`` cannot read the
request. It records every request body it answered. It is a stand-in for checks, never a model.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

__all__ = ["FakeChatEndpoint", "request_text", "shared_endpoint"]

Answer = Callable[[dict[str, Any]], str]


def request_text(body: dict[str, Any]) -> str:
    """The text of a request's last user message (its text parts joined)."""
    for message in reversed(body.get("messages", [])):
        if message.get("role") != "user":
            continue
        content = message.get("content")
        if isinstance(content, str):
            return content
        return "".join(part.get("text", "") for part in content or [] if isinstance(part, dict) and part.get("type") == "text")
    return ""


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        """Keep test output quiet."""

    def do_POST(self) -> None:  # noqa: N802 - http.server's naming
        if self.path.rstrip("/") != "/v1/chat/completions":
            self._reply(404, {"error": {"message": f"no route {self.path}"}})
            return
        try:
            body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))))
            content = self.server.answer(body)
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            self._reply(400, {"error": {"message": f"bad request: {exc}"}})
            return
        with self.server.lock:
            self.server.bodies.append(body)
        self._reply(200, {
            "id": f"fake-{len(self.server.bodies)}",
            "object": "chat.completion",
            "model": body.get("model", ""),
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
        })

    def _reply(self, status: int, payload: dict[str, Any]) -> None:
        data = json.dumps(payload).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, answer: Answer) -> None:
        super().__init__(("127.0.0.1", 0), _Handler)
        self.answer = answer
        self.lock = threading.Lock()
        self.bodies: list[dict[str, Any]] = []


class FakeChatEndpoint:
    """The fake endpoint, answering with ``answer(body)`` until :meth:`stop` (or process exit)."""

    def __init__(self, answer: Answer, name: str = "fake-chat-endpoint") -> None:
        self._server = _Server(answer)
        self._thread = threading.Thread(target=self._server.serve_forever, args=(0.05,), name=name, daemon=True)
        self._thread.start()

    @property
    def base_url(self) -> str:
        """``http://127.0.0.1:PORT/v1``."""
        return f"http://127.0.0.1:{self._server.server_address[1]}/v1"

    @property
    def requests(self) -> int:
        """How many requests it has answered."""
        return len(self._server.bodies)

    @property
    def bodies(self) -> list[dict[str, Any]]:
        """The request bodies it answered, in order."""
        with self._server.lock:
            return list(self._server.bodies)

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5)

    def __enter__(self) -> FakeChatEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


_SHARED: dict[str, FakeChatEndpoint] = {}
_SHARED_LOCK = threading.Lock()


def shared_endpoint(name: str, make: Callable[[], FakeChatEndpoint]) -> FakeChatEndpoint:
    """One endpoint per ``name`` per process, made by ``make()`` on first use (a plugin's
    contract checks share theirs)."""
    with _SHARED_LOCK:
        if name not in _SHARED:
            _SHARED[name] = make()
        return _SHARED[name]
