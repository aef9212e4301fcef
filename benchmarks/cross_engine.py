"""The same joint trajectories in two physics engines: each task's reference in MuJoCo and PyBullet.

For every installed task (or those named with ``--tasks``) the task suite's scripted reference
trajectory (capability ``reference``; what ``caster tasks verify`` runs) is executed, unchanged,
by each simulator plugin built through the registry (``mujoco`` and ``pybullet`` by default),
and judged by the task's success predicate. Per task it reports whether each engine succeeds,
the predicate's reasons where one fails, and the difference between the engines' final poses of
each target object: position distance (m) and rotation angle (deg), at the last frame.

Prints one line per task, then as its last line one JSON object: ``tasks`` (per task:
``success`` per engine, ``both_succeed``, ``final_pose_difference`` per target with ``position_m``
and ``rotation_deg``, ``reasons``, ``seconds`` per engine) and the counts ``tasks_run``,
``both_succeed`` and ``succeed`` per engine.

    .venv/bin/python benchmarks/cross_engine.py [--tasks banana_in_pan close_lid] [--engines mujoco pybullet]

With ``--bench DIR`` it is the sim-to-sim evaluation of a finished ``caster bench`` instead
(:mod:`caster_core.transfer_gap`, what ``caster bench --eval-world`` runs after the bench):
every trajectory the bench executed is executed again, unchanged, in ``--eval-engine``
(default ``pybullet``) in the same evaluation world, and judged by the task's predicate; per
task and method the same-engine score, the other engine's and the transfer gap. It writes
``<DIR>/transfer_<engine>.json`` and ``.md``; the last line printed is one JSON object with the
per-method overall figures.

    .venv/bin/python benchmarks/cross_engine.py --bench bench/ [--eval-engine pybullet]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.geometry import quat_angle
from caster_core.plugin import Kind
from caster_core.predicates import evaluate_rollout
from caster_core.registry import Registry
from caster_core.tasks import task_names


def run_task(registry: Registry, simulators: dict[str, Any], suite_name: str, name: str) -> dict[str, Any]:
    suite = registry.create(Kind.TASK_SUITE, suite_name)
    task = suite.load(name)
    q, g = (np.asarray(a, float) for a in suite.reference(name))
    success, reasons, seconds, final = {}, {}, {}, {}
    for engine, simulator in simulators.items():
        start = time.perf_counter()
        simulator.load(task.scene)
        rollout = simulator.rollout(q[None], g[None], task.clock.fps)
        seconds[engine] = round(time.perf_counter() - start, 2)
        report = evaluate_rollout(task.success, task, rollout)
        success[engine] = bool(report.passed[0])
        reasons[engine] = list(report.reasons[0])
        names = list(rollout.object_names)
        final[engine] = {t: rollout.object_poses[0, -1, names.index(t)] for t in task.targets if t in names}
    engines = list(simulators)
    difference = {}
    if len(engines) >= 2:
        a, b = final[engines[0]], final[engines[1]]
        for target in a:
            pa, pb_ = a[target], b[target]
            difference[target] = {
                "position_m": round(float(np.linalg.norm(pa[:3] - pb_[:3])), 4),
                "rotation_deg": round(float(np.degrees(quat_angle(pa[3:], pb_[3:]))), 2),
            }
    return {"success": success, "both_succeed": all(success.values()), "final_pose_difference": difference,
            "reasons": {e: r for e, r in reasons.items() if not success[e]}, "seconds": seconds}


def _close(simulator: Any) -> None:
    close = getattr(simulator, "close", None)
    if callable(close):
        close()


def bench_transfer(bench_dir: Path, engine: str) -> None:
    from caster_core.transfer_gap import transfer_gap

    result = transfer_gap(bench_dir, engine, Registry.discover())
    print(result.markdown(), end="")
    print(json.dumps({"engine": engine, "overall": result.to_dict()["overall"]}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", default=None, help="task names (default: every installed task)")
    parser.add_argument("--engines", nargs=2, default=["mujoco", "pybullet"], help="two simulator plugins")
    parser.add_argument("--bench", type=Path, default=None, help="a finished caster bench folder: re-execute its trajectories")
    parser.add_argument("--eval-engine", default="pybullet", help="with --bench: the simulator plugin that executes them")
    args = parser.parse_args()
    if args.bench is not None:
        bench_transfer(args.bench, args.eval_engine)
        return

    registry = Registry.discover()
    names = task_names(registry)
    chosen = args.tasks or sorted(names)
    unknown = [n for n in chosen if n not in names]
    if unknown:
        raise SystemExit(f"unknown tasks {unknown}; installed: {sorted(names)}")
    simulators = {engine: registry.create(Kind.SIMULATOR, engine) for engine in args.engines}
    results = {}
    try:
        for name in chosen:
            result = run_task(registry, simulators, names[name], name)
            results[name] = result
            shown = ", ".join(f"{e} {'ok' if s else 'FAIL'}" for e, s in result["success"].items())
            diff = "; ".join(f"{t} {d['position_m'] * 100:.1f} cm {d['rotation_deg']:.1f} deg"
                             for t, d in result["final_pose_difference"].items())
            print(f"{name}: {shown}; final target pose difference: {diff}; seconds {result['seconds']}", flush=True)
            for engine, why in result["reasons"].items():
                print(f"  {engine}: {'; '.join(why)}", flush=True)
    finally:
        for simulator in simulators.values():
            _close(simulator)
    summary = {
        "tasks": results,
        "tasks_run": len(results),
        "both_succeed": sum(r["both_succeed"] for r in results.values()),
        "succeed": {e: sum(r["success"][e] for r in results.values()) for e in args.engines},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
