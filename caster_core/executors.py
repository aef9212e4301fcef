"""The built-in Executor: a local process pool (``local``), registered like any plugin."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

T = TypeVar("T")
R = TypeVar("R")


class LocalExecutorConfig(PluginConfig):
    max_workers: int | None = Field(
        default=None, ge=1, description="Worker processes; null = one per CPU core. 1 runs in this process."
    )
    start_method: str = Field(
        default="spawn",
        pattern="^(spawn|forkserver|fork)$",
        description="How workers start; spawn is safe with threads and native libraries.",
    )


class LocalExecutor:
    """Runs items in a pool of local worker processes, results in input order."""

    def __init__(self, config: LocalExecutorConfig) -> None:
        self._config = config
        self._max_workers = config.max_workers or os.cpu_count() or 1

    @property
    def max_workers(self) -> int:
        return self._max_workers

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        items = list(items)
        workers = min(self._max_workers, len(items))
        if workers <= 1:
            return [fn(item) for item in items]
        context = multiprocessing.get_context(self._config.start_method)
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            return list(pool.map(fn, items))


LOCAL = PluginSpec(
    kind=Kind.EXECUTOR,
    name="local",
    factory=LocalExecutor,
    config=LocalExecutorConfig,
    summary="Runs independent work items in local worker processes.",
)
