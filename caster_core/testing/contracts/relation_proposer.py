"""Checks for RelationProposers, on the tiny task with and without its own relations."""

from __future__ import annotations

from caster_core.plugin import Kind
from caster_core.specs import TaskSpec
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.fixtures import tiny_task
from caster_core.types import Relation


def _tasks() -> tuple[tuple[str, TaskSpec], ...]:
    task = tiny_task()
    return (("tiny task", task), ("tiny task without relations", task.model_copy(update={"relations": ()})))


@contract(Kind.RELATION_PROPOSER)
def relations_name_task_objects(ctx: CheckContext) -> None:
    """propose returns a non-empty tuple of Relations over scene objects, one of them about a
    target of the task."""
    proposer = ctx.build()
    for what, task in _tasks():
        relations = proposer.propose(task)
        require(isinstance(relations, tuple) and len(relations) > 0, f"{what}: expected a non-empty tuple, got {relations!r}")
        names = set(task.scene.object_names())
        for relation in relations:
            require(isinstance(relation, Relation), f"{what}: a {type(relation).__name__}, not a Relation")
            require(relation.target in names, f"{what}: target '{relation.target}' is not a scene object {sorted(names)}")
            require(relation.context is None or relation.context in names,
                    f"{what}: context '{relation.context}' is not a scene object {sorted(names)}")
        require(any(r.target in task.targets for r in relations), f"{what}: no relation is about a target {task.targets}")


@contract(Kind.RELATION_PROPOSER)
def deterministic(ctx: CheckContext) -> None:
    """The same task gives the same relations twice, and from a fresh instance."""
    first, second = ctx.build(), ctx.build()
    for what, task in _tasks():
        a = first.propose(task)
        require(a == first.propose(task) and a == second.propose(task), f"{what}: propose is not the same every time")
