"""The ``paper`` TaskSuite: twelve task files shipped in ``caster_tasks/tasks`` and a scripted
reference trajectory per task (:mod:`caster_tasks.references`)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import UnknownPluginError
from caster_core.specs import EmptyConfig, TaskSpec
from caster_core.tasks import load_task_file

TASK_DIR = Path(__file__).parent / "tasks"

@cache
def _load(path: Path) -> TaskSpec:
    return load_task_file(path)


class PaperSuite:
    """The paper's tasks by name; capability ``reference``: a scripted trajectory per task."""

    def __init__(self, config: EmptyConfig | None = None) -> None:
        self.config = config or EmptyConfig()

    def names(self) -> tuple[str, ...]:
        """The task names, sorted."""
        return tuple(sorted(p.stem for p in TASK_DIR.glob("*.yaml")))

    def path(self, name: str) -> Path:
        """The task file of ``name``."""
        if name not in self.names():
            raise UnknownPluginError(f"task suite 'paper': no task named '{name}'", f"tasks: {', '.join(self.names())}")
        return TASK_DIR / f"{name}.yaml"

    def load(self, name: str) -> TaskSpec:
        """The task ``name``, validated and its scene checked."""
        return _load(self.path(name))

    def reference(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The scripted reference of ``name`` on the task's clock: joint targets ``(T, J)`` (rad)
        and gripper targets ``(T,)`` in [0, 1] (1 = closed), ``T = clock.num_frames``."""
        from caster_tasks.references import reference_trajectory

        return reference_trajectory(self.load(name))
