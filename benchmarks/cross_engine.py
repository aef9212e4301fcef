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

With ``--bench DIR`` it is the sim-to-sim evaluation of a finished ``caster bench`` instead:
every trajectory the bench executed (optimized in the bench's twin, ``<task>/<method>/optimizer/
run_<r>_exec_<e>.npz``) is executed again, unchanged, in ``--eval-engine`` (default ``pybullet``)
in the very evaluation world of that execution (redrawn from the run's pipeline seed, run and
execution, and checked against the perturbation the run recorded), and judged by the task's
success predicate. Per task and method it reports the same-engine score (the bench's own
executions, read back) next to the other engine's and the transfer gap (same-engine minus
other-engine, in score points), scored like the bench (:func:`caster_core.evaluation.summarize`:
a run scores the share of its executions that succeed; a run without a trajectory scores 0
in both). It writes ``<DIR>/transfer_<engine>.json`` and ``.md``; the last line printed is
one JSON object with the per-method overall figures.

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


def reexecute_run_dir(registry: Registry, run_dir: Path, engine: str) -> tuple[list[Any], list[Any]]:
    """The bench's own outcomes and ``engine``'s outcomes of every run of one method's run
    directory: two lists (one item per optimization run) of lists of RunOutcome."""
    import yaml

    from caster_core.evaluation import EvaluationWorldSettings, RunOutcome, apply_perturbation, draw_perturbation
    from caster_core.pipeline.transfer import evaluation_world_seed
    from caster_core.tasks import load_task_file
    from caster_core.trajectoryfile import read_trajectory

    spec = yaml.safe_load((run_dir / "spec.yaml").read_text(encoding="utf-8"))
    task = load_task_file(run_dir / "task.yaml")
    settings = EvaluationWorldSettings.model_validate(spec["transfer"]["evaluation_world"])
    seed = int(spec["seed"])
    simulator = registry.create(Kind.SIMULATOR, engine)
    same, other = [], []
    try:
        for record_path in sorted((run_dir / "optimizer").glob("run_[0-9][0-9][0-9].json")):
            record = json.loads(record_path.read_text(encoding="utf-8"))
            run = int(record["run"])
            if record.get("status") != "executed":
                reason = record.get("reason", record.get("status", "no trajectory"))
                same.append([RunOutcome(None, str(reason))])
                other.append([RunOutcome(None, str(reason))])
                continue
            mine, theirs = [], []
            for execution in record["executions"]:
                e = int(execution["execution"])
                perturbation = draw_perturbation(task.scene, evaluation_world_seed(seed, run, e), settings)
                if json.loads(json.dumps(perturbation.to_dict())) != execution["world"]:
                    raise SystemExit(f"{record_path}: execution {e}'s evaluation world cannot be redrawn from its seed")
                trajectory = read_trajectory(record_path.with_name(f"run_{run:03d}_exec_{e}"))
                simulator.load(apply_perturbation(task.scene, perturbation))
                rollout = simulator.rollout(trajectory.joint_positions[None], trajectory.gripper_commands[None], trajectory.fps)
                report = evaluate_rollout(task.success, task, rollout)
                mine.append(RunOutcome(bool(execution["success"]), str(execution.get("reason", ""))))
                theirs.append(RunOutcome(bool(report.passed[0]), report.explain(0)))
            same.append(mine)
            other.append(theirs)
    finally:
        _close(simulator)
    return same, other


def bench_transfer(bench_dir: Path, engine: str) -> None:
    from caster_core.evaluation import summarize

    registry = Registry.discover()
    rows: dict[str, dict[str, Any]] = {}
    pooled: dict[str, tuple[list[Any], list[Any]]] = {}
    for task_dir in sorted(p for p in bench_dir.iterdir() if p.is_dir()):
        for run_dir in sorted(p for p in task_dir.iterdir() if (p / "optimizer").is_dir() and (p / "spec.yaml").is_file()):
            start = time.perf_counter()
            same, other = reexecute_run_dir(registry, run_dir, engine)
            if not same:
                continue
            a, b = summarize(same, task_dir.name), summarize(other, task_dir.name)
            rows.setdefault(task_dir.name, {})[run_dir.name] = {
                "same_engine": {"mean": a.mean, "standard_error": a.standard_error},
                engine: {"mean": b.mean, "standard_error": b.standard_error},
                "gap": a.mean - b.mean, "runs": a.num_runs, "executions": a.num_executions,
            }
            pooled.setdefault(run_dir.name, ([], []))
            pooled[run_dir.name][0].extend(same)
            pooled[run_dir.name][1].extend(other)
            print(f"{task_dir.name}/{run_dir.name}: same engine {a.mean:.0%} ± {a.standard_error:.0%}, "
                  f"{engine} {b.mean:.0%} ± {b.standard_error:.0%}, gap {100 * (a.mean - b.mean):+.0f} points "
                  f"({a.num_executions} executions, {time.perf_counter() - start:.1f} s)", flush=True)
    if not rows:
        raise SystemExit(f"{bench_dir}: no bench run directories (<task>/<method>/optimizer/) found")
    overall = {}
    for method, (same, other) in pooled.items():
        a, b = summarize(same), summarize(other)
        overall[method] = {"same_engine": a.mean, "same_engine_se": a.standard_error, engine: b.mean,
                           f"{engine}_se": b.standard_error, "gap": a.mean - b.mean, "runs": a.num_runs}
    results = bench_dir / "results.json"
    order = json.loads(results.read_text(encoding="utf-8")).get("methods", []) if results.is_file() else []
    methods = [m for m in order if m in overall] + sorted(m for m in overall if m not in order)
    overall = {m: overall[m] for m in methods}

    def cell(mean: float, se: float) -> str:
        return f"{100 * mean:.0f} ± {100 * se:.0f}"

    lines = [f"| task | {' | '.join(f'{m} same / {engine} (gap)' for m in methods)} |",
             "|---" * (len(methods) + 1) + "|"]
    for task, by_method in rows.items():
        cells = []
        for m in methods:
            r = by_method.get(m)
            cells.append("" if r is None else f"{cell(r['same_engine']['mean'], r['same_engine']['standard_error'])} / "
                         f"{cell(r[engine]['mean'], r[engine]['standard_error'])} ({100 * r['gap']:+.0f})")
        lines.append(f"| {task} | {' | '.join(cells)} |")
    totals = [f"{cell(o['same_engine'], o['same_engine_se'])} / {cell(o[engine], o[engine + '_se'])} ({100 * o['gap']:+.0f})"
              for o in overall.values()]
    lines.append(f"| overall | {' | '.join(totals)} |")
    (bench_dir / f"transfer_{engine}.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (bench_dir / f"transfer_{engine}.json").write_text(json.dumps({"engine": engine, "tasks": rows, "overall": overall},
                                                                  indent=2), encoding="utf-8")
    print("\n".join(lines))
    print(json.dumps({"engine": engine, "overall": overall}))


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
