"""A client for OpenAI-compatible chat-completions servers (vLLM, SGLang, Ollama, hosted APIs).

Model plugins that ask a language or vision-language model (the ``vlm`` validator, the ``llm``
relation proposer) share it: :class:`ChatClient` POSTs a request body to
``<base_url>/chat/completions`` with the standard library only, retries what is worth retrying
(connection failures, timeouts, HTTP 429 and 5xx, and replies the caller cannot parse), and
raises one error with a hint when no try gave a usable reply. A request the server refuses
(another HTTP 4xx) is a configuration problem and is not retried.

The caller parses the reply: :func:`reply_content` takes the text out of a response and
:func:`extract_json_object` the first JSON object out of the text (bare, in a fence, or amid
prose); a parser raises ``ValueError`` to have the request tried again.

Answers are kept: inside :func:`answers_in` (the pipeline runner opens it on the run directory's
``answers/`` folder for the whole run), every response that parsed is written to
``<sha256 of the request body>.json`` with the model and temperature it was asked with, and the
same request is answered from that file without asking the server again. The request body holds
the model, the temperature, the seed and the whole conversation, so a resumed run, or another
method of the same bench task, gets the very answer the first run got.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import http.client
import json
import os
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from caster_core.errors import BadInputError, CasterError
from caster_core.logs import get_logger
from caster_core.pipeline.rundir import write_json

__all__ = ["ChatClient", "ChatError", "ChatRequestRejected", "answers_in", "extract_json_object", "reply_content"]

_ANSWERS: contextvars.ContextVar[Path | None] = contextvars.ContextVar("caster_chat_answers", default=None)


@contextlib.contextmanager
def answers_in(folder: Path) -> Iterator[Path]:
    """Keep and reuse the model answers of every :class:`ChatClient` in ``folder`` while the
    context is open (module docstring)."""
    token = _ANSWERS.set(Path(folder))
    try:
        yield Path(folder)
    finally:
        _ANSWERS.reset(token)


def _request_key(body: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode("utf-8")).hexdigest()

T = TypeVar("T")


class ChatError(CasterError):
    """The model endpoint could not give a usable reply (unreachable, timed out, bad replies)."""

    default_hint = "check that the server at base_url is running and serves the configured model"


class ChatRequestRejected(ChatError):
    """The server refused the request (HTTP 4xx other than 429): a config problem, not retried."""

    exit_code = 2


class _Retryable(Exception):
    """One try failed in a way worth trying again; the message says how."""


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


def reply_content(payload: Any) -> tuple[str, str | None]:
    """``(text, finish_reason)`` of a chat-completions response's first choice; raises
    ``ValueError`` when there is none or it is empty."""
    try:
        choice = payload["choices"][0]
        content = choice["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise ValueError("the response has no choices[0].message.content") from None
    if isinstance(content, list):  # some servers return content parts
        content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
    if not isinstance(content, str) or not content.strip():
        raise ValueError("the model's reply is empty")
    return content, choice.get("finish_reason")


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


class ChatClient:
    """Sends chat-completions requests to ``base_url`` for the plugin called ``who`` (named in
    every error, e.g. ``"validator 'vlm'"``). The API key, if any, is read from the environment
    variable ``api_key_env`` when the client is built."""

    def __init__(self, who: str, base_url: str, *, api_key_env: str | None = None, timeout_s: float = 120.0,
                 retries: int = 2, retry_delay_s: float = 1.0,
                 rejected_hint: Callable[[int], str] | None = None, malformed_hint: str | None = None) -> None:
        self.who, self.base_url = who, base_url
        self.url = base_url + "/chat/completions"
        self.timeout_s, self.retries, self.retry_delay_s = timeout_s, retries, retry_delay_s
        self._rejected_hint, self._malformed_hint = rejected_hint, malformed_hint
        self._key: str | None = None
        if api_key_env is not None:
            key = os.environ.get(api_key_env)
            if not key:
                raise BadInputError(
                    f"{who}: the environment variable {api_key_env} (api_key_env) is not set",
                    f"export {api_key_env}=<key>, or set api_key_env: null for a server without a key",
                )
            self._key = key

    def ask(self, body: dict[str, Any], parse: Callable[[Any], T]) -> T:
        """POST ``body`` and return ``parse(response JSON)``, trying ``retries`` more times when a
        try fails or ``parse`` raises ``ValueError``; :class:`ChatError` when none succeeds."""
        folder = _ANSWERS.get()
        kept = folder / f"{_request_key(body)}.json" if folder is not None else None
        if kept is not None and kept.is_file():
            try:
                return parse(json.loads(kept.read_text(encoding="utf-8"))["response"])
            except (ValueError, KeyError, TypeError) as exc:  # damaged or foreign: ask again, overwrite it
                get_logger(plugin=self.who).warning("kept answer unreadable, asking again", file=str(kept), error=str(exc))
        data = json.dumps(body).encode("utf-8")
        tries = self.retries + 1
        last = ""
        for attempt in range(tries):
            if attempt:
                time.sleep(self.retry_delay_s * 2 ** (attempt - 1))
            try:
                payload = self._post(data)
                result = parse(payload)
            except _Retryable as exc:
                last = str(exc)
                continue
            except ValueError as exc:
                last = f"malformed reply: {exc}"
                continue
            if kept is not None:
                kept.parent.mkdir(parents=True, exist_ok=True)
                write_json(kept, {"model": body.get("model"), "temperature": body.get("temperature"),
                                  "url": self.url, "response": payload})
            return result
        raise ChatError(f"{self.who}: no usable reply from {self.url} after {tries} tries; last: {last}", self._hint(last))

    def _hint(self, last: str) -> str:
        base = self.base_url
        if last.startswith("malformed"):
            return self._malformed_hint or f"the model at {base} did not answer in the asked format: raise max_tokens or adjust the prompt"
        if "timed out" in last:
            return f"the server at {base} is slow or stuck: raise timeout_s (now {self.timeout_s}) or retries"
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
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                raw = response.read()
        except urllib.error.HTTPError as exc:
            message = _server_message(exc)
            if exc.code == 429 or exc.code >= 500:
                raise _Retryable(f"HTTP {exc.code}: {message}") from None
            hint = self._rejected_hint(exc.code) if self._rejected_hint else self._default_rejected_hint(exc.code)
            raise ChatRequestRejected(f"{self.who}: {self.url} refused the request: HTTP {exc.code}: {message}", hint) from None
        except urllib.error.URLError as exc:
            reason = exc.reason
            if isinstance(reason, (TimeoutError, socket.timeout)):
                raise _Retryable(f"timed out after {self.timeout_s} s") from None
            raise _Retryable(f"cannot connect: {reason}") from None
        except (TimeoutError, socket.timeout):
            raise _Retryable(f"timed out after {self.timeout_s} s") from None
        except http.client.IncompleteRead as exc:
            raise _Retryable(f"truncated reply: the connection closed after {len(exc.partial)} bytes") from None
        except (http.client.HTTPException, ConnectionError, OSError) as exc:
            raise _Retryable(f"connection failed: {type(exc).__name__}: {exc}") from None
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"the response body is not JSON ({exc})") from None

    def _default_rejected_hint(self, code: int) -> str:
        if code in (401, 403):
            return f"the server at {self.base_url} wants a key: put it in an environment variable and name it in api_key_env"
        if code == 404:
            return "check base_url (it should end in /v1) and the model name"
        return f"check the model name and the request settings against what the server at {self.base_url} accepts"
