"""Progress reporting for long stages. The runner reports through :class:`Progress`; the CLI
passes :class:`RichProgress` on a terminal, tests and libraries get :class:`NoProgress`."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any, Protocol


class Progress(Protocol):
    def track(self, description: str, total: int) -> contextlib.AbstractContextManager[Callable[[], None]]:
        """A context whose value is called once per finished item."""
        ...


class NoProgress:
    """Reports nothing."""

    @contextlib.contextmanager
    def track(self, description: str, total: int) -> Iterator[Callable[[], None]]:
        yield lambda: None


class RichProgress:
    """A rich progress bar per stage, on stderr."""

    def __init__(self, console: Any | None = None) -> None:
        from rich.console import Console

        self._console = console or Console(stderr=True)

    @contextlib.contextmanager
    def track(self, description: str, total: int) -> Iterator[Callable[[], None]]:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
        with Progress(*columns, console=self._console, transient=False) as bar:
            task = bar.add_task(description, total=total)
            yield lambda: bar.advance(task)
