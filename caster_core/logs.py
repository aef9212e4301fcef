"""Structured logging. Library code only calls :func:`get_logger`; the CLI alone configures
output (:func:`configure`): a console renderer on a TTY, one JSON object per line otherwise."""

from __future__ import annotations

import logging
import sys
from typing import Any, TextIO

import structlog

from caster_core.errors import BadInputError


def get_logger(**bound: Any) -> Any:
    """A structlog logger with ``bound`` key/values (run, stage, plugin, ...)."""
    return structlog.get_logger("caster").bind(**bound)


class _CurrentStderr:
    """Writes to whatever ``sys.stderr`` is at the time of writing (it may be replaced, for
    example by a test harness, after logging is configured)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()

    def isatty(self) -> bool:
        return sys.stderr.isatty()


_settings: tuple[str, bool | None] | None = None


def current_settings() -> tuple[str, bool | None] | None:
    """The ``(level, json)`` of the last :func:`configure` to stderr, for a worker process to
    repeat; None when logging was not configured (or goes to another stream)."""
    return _settings


def configure(level: str = "info", json: bool | None = None, stream: TextIO | None = None) -> None:
    """Send logs to ``stream`` (stderr): JSON lines unless ``stream`` is a TTY or ``json`` is False."""
    levels = ("debug", "info", "warning", "error")
    if level.lower() not in levels:
        raise BadInputError(f"log level {level!r} is not a level", f"use one of {', '.join(levels)} (--log-level or CASTER_LOG_LEVEL)")
    global _settings
    _settings = (level, json) if stream is None else None
    stream = stream or _CurrentStderr()  # type: ignore[assignment]
    use_json = (not stream.isatty()) if json is None else json
    renderer: Any = structlog.processors.JSONRenderer() if use_json else structlog.dev.ConsoleRenderer(colors=stream.isatty())
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(logging.getLevelNamesMapping()[level.upper()]),
        logger_factory=structlog.PrintLoggerFactory(file=stream),
        cache_logger_on_first_use=False,
    )
