"""Open-loop robustness of the paper references: each task's reference, computed on the
nominal scene, replayed in a twin with the task's targets shifted (a hinged target moves with
its parent, parts with what they hang on, particles start in their shifted vessel), judged by
the task's success predicate. Optionally also in the protocol's evaluation worlds
(``perturb_scene(task.scene, np.random.default_rng([777, i]))``, default settings), which move
every free object and scale masses and frictions.

By default the shifts are 1 cm along +x, -x, +y and -y; ``--grid -0.01,0,0.01`` replays the
full grid of ``(dx, dy)`` over those values (3 x 3 = 9 shifts). Prints one line per task:
``name  passed/total  [verdict per shift]``, and for tasks with a ``poured_fraction``
predicate the poured share of every replay; ``--json`` adds one JSON object per task.

    MUJOCO_GL=egl .venv/bin/python plugins/caster-tasks/scripts/perturbation_probe.py [NAME ...]
        [--grid -0.01,0,0.01] [--simulator mujoco|pybullet] [--sim sleep=true] [--eval-worlds 10] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import yaml

from caster_core.cavities import container_cavity
from caster_core.evaluation import perturb_scene
from caster_core.geometry import invert_pose, transform_points
from caster_core.predicates import PouredFractionPredicate, evaluate_rollout
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.types import RolloutBatch
from caster_tasks.suite import PaperSuite

SHIFTS_M = ((0.01, 0.0), (-0.01, 0.0), (0.0, 0.01), (0.0, -0.01))
EVAL_WORLD_SEED = 777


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


def evaluation_world(task: TaskSpec, index: int) -> TaskSpec:
    """``task`` in the protocol's evaluation world ``index`` (seed ``[777, index]``, default settings)."""
    scene = perturb_scene(task.scene, np.random.default_rng([EVAL_WORLD_SEED, index]))
    return task.model_copy(update={"scene": scene})


def grid_shifts(values: Sequence[float]) -> tuple[tuple[float, float], ...]:
    """Every ``(dx, dy)`` with both in ``values``."""
    return tuple((float(dx), float(dy)) for dx, dy in itertools.product(values, values))


def pour_predicates(predicate: Any) -> Iterator[PouredFractionPredicate]:
    """The ``poured_fraction`` predicates in a success tree."""
    if isinstance(predicate, PouredFractionPredicate):
        yield predicate
    for child in getattr(predicate, "of", ()) or ():
        yield from pour_predicates(child)


def poured_fractions(task: TaskSpec, rollout: RolloutBatch) -> list[float]:
    """The final share of each ``poured_fraction`` predicate's group inside its vessel, row 0."""
    index = {name: m for m, name in enumerate(rollout.object_names)}
    out = []
    for pred in pour_predicates(task.success):
        names = task.scene.particle_names(pred.group)
        final = rollout.object_poses[0, -1]
        centres = final[[index[n] for n in names], :3]
        p_V = transform_points(invert_pose(final[index[pred.vessel]]), centres)
        cavity = container_cavity(task.scene.object(pred.vessel))
        out.append(float(np.mean(cavity.contains(p_V, pred.above_rim_m))))
    return out


def replay(simulator: Any, world: TaskSpec, q: np.ndarray, g: np.ndarray) -> tuple[bool, list[float], RolloutBatch]:
    """Roll ``q``, ``g`` out once in ``world``; its verdict and poured shares."""
    simulator.load(world.scene)
    rollout = simulator.rollout(q[None], g[None], world.clock.fps)
    passed = bool(evaluate_rollout(world.success, world, rollout).passed[0])
    return passed, poured_fractions(world, rollout), rollout


def _sim_config(pairs: Sequence[str]) -> dict[str, Any]:
    config: dict[str, Any] = {}
    for pair in pairs:
        field, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"--sim expects FIELD=VALUE, got {pair!r}")
        config[field] = yaml.safe_load(value)
    return config


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="paper tasks (default: all)")
    parser.add_argument("--grid", help="comma-separated shift values (m); every (dx, dy) pair of them "
                        "(default: 1 cm along +x, -x, +y, -y)")
    parser.add_argument("--simulator", default="mujoco", help="simulator plugin (default: mujoco)")
    parser.add_argument("--sim", action="append", default=[], metavar="FIELD=VALUE",
                        help="simulator config field (YAML value), e.g. --sim sleep=true; repeatable")
    parser.add_argument("--eval-worlds", type=int, default=0, metavar="N",
                        help="also replay in evaluation worlds 0..N-1 (seed [777, i], default settings)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per task as well")
    args = parser.parse_args(argv)
    shifts = grid_shifts([float(v) for v in args.grid.split(",")]) if args.grid else SHIFTS_M
    suite = PaperSuite()
    simulator = Registry.discover().create("simulator", args.simulator, _sim_config(args.sim))
    try:
        for name in args.names or suite.names():
            t0 = time.perf_counter()
            task = suite.load(name)
            q, g = suite.reference(name)
            cases = [(f"shift({dx:+.3f},{dy:+.3f})", shifted(task, dx, dy)) for dx, dy in shifts]
            cases += [(f"world{i}", evaluation_world(task, i)) for i in range(args.eval_worlds)]
            rows = []
            for label, world in cases:
                passed, fractions, _ = replay(simulator, world, q, g)
                rows.append({"case": label, "passed": passed, "poured": fractions})
            n_shift = len(shifts)
            ok_shift = sum(r["passed"] for r in rows[:n_shift])
            line = f"{name:24s} {ok_shift}/{n_shift}  {[r['passed'] for r in rows[:n_shift]]}"
            if args.eval_worlds:
                ok_world = sum(r["passed"] for r in rows[n_shift:])
                line += f"  worlds {ok_world}/{args.eval_worlds}"
            print(line, flush=True)
            if any(r["poured"] for r in rows):
                for r in rows:
                    shares = ", ".join(f"{100 * f:.0f}%" for f in r["poured"])
                    print(f"    {r['case']:22s} {'ok  ' if r['passed'] else 'FAIL'} poured {shares}", flush=True)
            if args.json:
                print(json.dumps({"task": name, "simulator": args.simulator, "config": _sim_config(args.sim),
                                  "rows": rows, "seconds": round(time.perf_counter() - t0, 2)}), flush=True)
    finally:
        simulator.close()


if __name__ == "__main__":
    main()
