"""Open-loop robustness of the paper references: each task's reference, computed on the
nominal scene, replayed in the MuJoCo twin with the task's targets shifted by 1 cm along +x,
-x, +y and -y (a hinged target moves with its parent, parts with what they hang on, particles
start in their shifted vessel), judged by the task's success predicate. Prints one line per task: ``name  passed/4  [verdict per shift]``.

    MUJOCO_GL=egl .venv/bin/python plugins/caster-tasks/scripts/perturbation_probe.py [NAME ...]
"""

from __future__ import annotations

import sys

from caster_tasks.suite import PaperSuite

from caster_core.predicates import evaluate_rollout
from caster_core.registry import Registry
from caster_core.specs import TaskSpec

SHIFTS_M = ((0.01, 0.0), (-0.01, 0.0), (0.0, 0.01), (0.0, -0.01))


def moved_objects(task: TaskSpec) -> set[str]:
    """The targets, with a hinged target replaced by its hinge parent (its root), and every
    object hinged to one of those (parts move with what they hang on)."""
    parent = {o.name: o.attached.parent for o in task.scene.objects if o.attached is not None}
    moved = set()
    for name in task.targets:
        while name in parent:
            name = parent[name]
        moved.add(name)
    grew = True
    while grew:
        extra = {child for child, p in parent.items() if p in moved} - moved
        moved |= extra
        grew = bool(extra)
    return moved


def shifted(task: TaskSpec, dx: float, dy: float) -> TaskSpec:
    """``task`` with :func:`moved_objects` shifted by ``(dx, dy)`` (m, W)."""
    data = task.model_dump(mode="json")
    moved = moved_objects(task)
    for obj in data["scene"]["objects"]:
        if obj["name"] in moved:
            obj["pose"][0] += dx
            obj["pose"][1] += dy
    return TaskSpec.model_validate(data)


def main(names: list[str]) -> None:
    suite = PaperSuite()
    simulator = Registry.discover().create("simulator", "mujoco")
    try:
        for name in names or suite.names():
            task = suite.load(name)
            q, g = suite.reference(name)
            verdicts = []
            for dx, dy in SHIFTS_M:
                world = shifted(task, dx, dy)
                simulator.load(world.scene)
                rollout = simulator.rollout(q[None], g[None], task.clock.fps)
                verdicts.append(bool(evaluate_rollout(world.success, world, rollout).passed[0]))
            print(f"{name:24s} {sum(verdicts)}/{len(verdicts)}  {verdicts}", flush=True)
    finally:
        simulator.close()


if __name__ == "__main__":
    main(sys.argv[1:])
