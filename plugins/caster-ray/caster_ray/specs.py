"""Config and spec of the ``ray`` Executor. Light: imports nothing heavy (ray is imported
when the executor first maps).

Use::

    caster bench --executor ray                                  # a local cluster for the run
    caster bench --executor ray --executor-set address=HOST:6379 --jobs 8
"""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["RAY", "RayExecutorConfig"]


class RayExecutorConfig(PluginConfig):
    """Where the Ray tasks run and how many at once."""

    address: str | None = Field(default=None, description=(
        "A running cluster (HOST:PORT, ray://HOST:PORT or auto); null starts a local cluster for the run and stops it after."))
    max_workers: int | None = Field(default=None, ge=1, description=(
        "Items run at once; null = the local cluster's CPU cores, or the cluster's CPUs."))
    cpus_per_item: float = Field(default=1.0, gt=0, description="CPUs Ray reserves for each item.")
    max_retries: int = Field(default=3, ge=0, le=100, description=(
        "Times an item is started again when its worker process dies; an exception raised by the item is never retried."))
    forward_env: tuple[str, ...] = Field(default=("CASTER_", "MUJOCO_GL", "PYOPENGL_PLATFORM", "OMP_NUM_THREADS"), description=(
        "Environment variables (names, or prefixes ending in _) that the workers of a cluster given by address get from "
        "this process; a local cluster's workers inherit all of them."))


RAY = PluginSpec(
    kind=Kind.EXECUTOR,
    name="ray",
    factory="caster_ray.executor:RayExecutor",
    config=RayExecutorConfig,
    summary="Runs independent work items as Ray tasks on a cluster given by address, or on a local one started for the run; "
            "a task whose worker dies is retried.",
    install_hint="pip install -e plugins/caster-ray",
)
