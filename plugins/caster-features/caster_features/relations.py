"""The RelationProposer ``task``: relations read off the task file."""

from __future__ import annotations

from caster_core.specs import TaskSpec
from caster_core.types import Relation
from caster_features.specs import TaskRelationsConfig

__all__ = ["TaskRelationProposer", "task_relations"]


def task_relations(task: TaskSpec, default_dimensions: tuple[str, ...] = ("x", "y", "z", "rotation")) -> tuple[Relation, ...]:
    """The task's ``relations`` in file order; when it lists none, one relation per target
    (in ``task.targets`` order) relative to the first context object, or to the world frame
    ``W`` when the task has no context, along ``default_dimensions``."""
    if task.relations:
        return tuple(Relation(r.target, r.context, tuple(r.dimensions)) for r in task.relations)
    context = task.context[0] if task.context else None
    return tuple(Relation(target, context, tuple(default_dimensions)) for target in task.targets)


class TaskRelationProposer:
    """Proposes :func:`task_relations` of the task (deterministic, no model)."""

    def __init__(self, config: TaskRelationsConfig) -> None:
        self.config = config

    def propose(self, task: TaskSpec) -> tuple[Relation, ...]:
        return task_relations(task, self.config.default_dimensions)
