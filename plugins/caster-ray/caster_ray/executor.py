"""The ``ray`` Executor: each item is one Ray task (a process of the cluster's worker pool,
reused from item to item, so what a worker loads once stays loaded), results in input order.

A worker process that dies (killed, out of memory, its node lost) fails only the item it was
running; Ray starts that item again, up to ``max_retries`` times, and items already finished
keep their results. An exception raised by ``fn`` is the item's result: it is not retried and
reaches the caller as the exception ``fn`` raised.
"""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from caster_core.errors import BadInputError
from caster_ray.specs import RayExecutorConfig

T = TypeVar("T")
R = TypeVar("R")


def caster_item(fn: Callable[[Any], Any], item: Any) -> Any:
    """What a Ray worker runs for one item (its process title reads ``ray::caster_item``)."""
    return fn(item)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail in seconds on a HOST:PORT nobody listens on (``ray.init`` would retry for minutes)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: ray resolves them
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise BadInputError(f"executor 'ray': cannot reach the cluster at {address}: {exc}",
                            "start it with `ray start --head` and pass the address it prints, or leave address unset for a "
                            "local cluster") from exc


class RayExecutor:
    """Maps items over Ray tasks; starts (and afterwards stops) a local cluster unless
    ``address`` names one, or this process is connected to one already."""

    def __init__(self, config: RayExecutorConfig) -> None:
        self._config = config

    @property
    def max_workers(self) -> int:
        if self._config.max_workers is not None or self._config.address is None:
            return self._config.max_workers or os.cpu_count() or 1
        with self._cluster() as ray:
            return self._capacity(ray)

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        items = list(items)
        if not items:
            return []
        with self._cluster() as ray:
            limit = self._config.max_workers or self._capacity(ray)
            remote = ray.remote(num_cpus=self._config.cpus_per_item, max_retries=self._config.max_retries,
                                retry_exceptions=False)(caster_item)
            fn_ref = ray.put(fn)
            pending: dict[Any, int] = {}
            results: dict[int, Any] = {}
            for index, item in enumerate(items):  # at most ``limit`` in flight, the next one as one finishes
                pending[remote.remote(fn_ref, item)] = index
                if len(pending) >= limit:
                    self._collect_one(ray, pending, results)
            while pending:
                self._collect_one(ray, pending, results)
            return [results[i] for i in range(len(items))]

    def _capacity(self, ray: Any) -> int:
        """Items the connected cluster's CPUs hold at once."""
        return max(1, int(ray.cluster_resources().get("CPU", 1) // self._config.cpus_per_item))

    @staticmethod
    def _collect_one(ray: Any, pending: dict[Any, int], results: dict[int, Any]) -> None:
        """Wait for one of ``pending`` and move its result into ``results``; on an exception
        raised by ``fn``, cancel the rest and raise it."""
        from ray.exceptions import RayTaskError

        (ref,), _ = ray.wait(list(pending), num_returns=1)
        index = pending.pop(ref)
        try:
            results[index] = ray.get(ref)
        except RayTaskError as exc:
            for other in pending:
                ray.cancel(other, force=True)
            cause = getattr(exc, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from exc
            raise

    @contextmanager
    def _cluster(self) -> Iterator[Any]:
        """``ray``, connected: to ``address``, to the cluster this process already uses, or to
        a local one started here and stopped on leaving."""
        try:
            import ray
        except ImportError as exc:  # pragma: no cover - ray is a dependency of this distribution
            raise BadInputError("executor 'ray' needs the ray package", "pip install -e plugins/caster-ray") from exc
        if ray.is_initialized():
            yield ray
            return
        local = self._config.address is None
        if not local:
            _check_reachable(self._config.address)
        # A local cluster's workers inherit this process's environment; a runtime_env would only
        # make Ray start fresh workers for it (a first item 3 s later on 2 cores).
        env = {} if local else {k: v for k, v in os.environ.items()
                                if any(k == p or (p.endswith("_") and k.startswith(p)) for p in self._config.forward_env)}
        try:
            cpus = math.ceil((self._config.max_workers or os.cpu_count() or 1) * self._config.cpus_per_item)
            ray.init(address=self._config.address, num_cpus=cpus if local else None,
                     include_dashboard=False, log_to_driver=True, configure_logging=False,
                     runtime_env={"env_vars": env} if env else None)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise BadInputError(f"executor 'ray': cannot reach the cluster at {self._config.address!r}: {exc}".splitlines()[0],
                                "start it with `ray start --head` and pass its address, or leave address unset for a local cluster"
                                ) from exc
        try:
            yield ray
        finally:
            ray.shutdown()
