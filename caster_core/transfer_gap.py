"""Sim-to-sim evaluation of a finished bench: its trajectories executed in another engine.

Every trajectory a bench executed (optimized in the bench's twin and written to
``<task>/<method>/optimizer/run_<r>_exec_<e>.npz``) is executed again, unchanged, by another
simulator plugin (``engine``, built through the registry) in the very evaluation world of that
execution: the world is redrawn from the run's pipeline seed, run and execution
(:func:`caster_core.pipeline.transfer.evaluation_world_seed`) and must equal the perturbation
the run recorded. Each is judged by the task's success predicate. Runs are scored as the bench
scores them (:func:`caster_core.evaluation.summarize`: a run scores the share of its executions
that succeed; a run that produced no trajectory, also every run of a method whose pipeline
failed before the optimizer, scores 0 in both engines).

Per task and method the result holds the same-engine score (the bench's own executions, read
back from ``run_<r>.json``), the other engine's score and the transfer gap (same-engine minus
other-engine). :func:`transfer_gap` writes ``transfer_<engine>.json`` and ``transfer_<engine>.md``
(rows tasks, columns methods, cells ``same / other (gap)`` in percent, a final ``overall`` row
pooling every run of every task) into the bench folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from caster_core.errors import BadInputError
from caster_core.evaluation import (
    EvaluationWorldSettings,
    RunOutcome,
    Summary,
    apply_perturbation,
    draw_perturbation,
    summarize,
)
from caster_core.pipeline.transfer import evaluation_world_seed
from caster_core.plugin import Kind
from caster_core.predicates import evaluate_rollout
from caster_core.registry import Registry
from caster_core.tasks import load_task_file
from caster_core.trajectoryfile import read_trajectory
from caster_core.yamlio import load_yaml

__all__ = ["MethodGap", "TransferGap", "reexecute_run", "transfer_gap"]


@dataclass(frozen=True)
class MethodGap:
    """One method on one task (or pooled over tasks): both engines' summaries."""

    same_engine: Summary
    other_engine: Summary

    @property
    def gap(self) -> float:
        """Same-engine minus other-engine score, in [-1, 1]."""
        return self.same_engine.mean - self.other_engine.mean

    def to_dict(self, engine: str) -> dict[str, Any]:
        return {
            "same_engine": {"mean": self.same_engine.mean, "standard_error": self.same_engine.standard_error},
            engine: {"mean": self.other_engine.mean, "standard_error": self.other_engine.standard_error},
            "gap": self.gap, "runs": self.same_engine.num_runs, "executions": self.same_engine.num_executions,
        }


@dataclass(frozen=True)
class TransferGap:
    """Per task, per method :class:`MethodGap`; ``overall`` per method pools every run."""

    engine: str
    methods: tuple[str, ...]
    tasks: dict[str, dict[str, MethodGap]]
    overall: dict[str, MethodGap]
    files: tuple[Path, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": 1, "engine": self.engine, "methods": list(self.methods),
            "tasks": {t: {m: g.to_dict(self.engine) for m, g in by.items()} for t, by in self.tasks.items()},
            "overall": {m: g.to_dict(self.engine) for m, g in self.overall.items()},
        }

    def markdown(self) -> str:
        def cell(gap: MethodGap | None) -> str:
            if gap is None:
                return ""
            a, b = gap.same_engine, gap.other_engine
            return (f"{100 * a.mean:.0f} ± {100 * a.standard_error:.0f} / {100 * b.mean:.0f} ± {100 * b.standard_error:.0f}"
                    f" ({100 * gap.gap:+.0f})")

        lines = [f"| task | {' | '.join(f'{m}: same / {self.engine} (gap)' for m in self.methods)} |",
                 "|---" * (len(self.methods) + 1) + "|"]
        for task, by_method in self.tasks.items():
            lines.append(f"| {task} | {' | '.join(cell(by_method.get(m)) for m in self.methods)} |")
        lines.append(f"| overall | {' | '.join(cell(self.overall.get(m)) for m in self.methods)} |")
        return "\n".join(lines) + "\n"


def reexecute_run(registry: Registry, run_dir: Path, engine: str) -> tuple[list[list[RunOutcome]], list[list[RunOutcome]]]:
    """The bench's own outcomes and ``engine``'s outcomes of every optimization run in one
    method's run directory (``spec.yaml``, ``task.yaml``, ``optimizer/run_<r>.json``): two
    lists, one item per run, each the outcomes of that run's executions."""
    spec = load_yaml(run_dir / "spec.yaml")
    records = sorted((run_dir / "optimizer").glob("run_[0-9][0-9][0-9].json"))
    if not records:  # a stage before the optimizer failed: every run is one without a trajectory, as the bench counts it
        nothing = [[RunOutcome(None, "the run produced no trajectory")] for _ in range(int(spec["transfer"]["runs"]))]
        return nothing, [list(r) for r in nothing]
    task = load_task_file(run_dir / "task.yaml")
    if task.success is None:
        raise BadInputError(f"{run_dir}: the task has no success predicate", "only tasks with one can be re-executed")
    settings = EvaluationWorldSettings.model_validate(spec["transfer"]["evaluation_world"])
    seed = int(spec["seed"])
    simulator = registry.create(Kind.SIMULATOR, engine)
    same: list[list[RunOutcome]] = []
    other: list[list[RunOutcome]] = []
    try:
        for record_path in records:
            record = json.loads(record_path.read_text(encoding="utf-8"))
            if record.get("status") != "executed":
                reason = str(record.get("reason", record.get("status", "no trajectory")))
                same.append([RunOutcome(None, reason)])
                other.append([RunOutcome(None, reason)])
                continue
            run = int(record["run"])
            mine, theirs = [], []
            for execution in record["executions"]:
                e = int(execution["execution"])
                perturbation = draw_perturbation(task.scene, evaluation_world_seed(seed, run, e), settings)
                if json.loads(json.dumps(perturbation.to_dict())) != execution["world"]:
                    raise BadInputError(f"{record_path}: execution {e}'s evaluation world does not redraw from its seed",
                                        "was the run made by another caster version?")
                trajectory = read_trajectory(record_path.with_name(f"run_{run:03d}_exec_{e}"))
                simulator.load(apply_perturbation(task.scene, perturbation))
                rollout = simulator.rollout(trajectory.joint_positions[None], trajectory.gripper_commands[None],
                                            trajectory.fps)
                report = evaluate_rollout(task.success, task, rollout)
                mine.append(RunOutcome(bool(execution["success"]), str(execution.get("reason", ""))))
                theirs.append(RunOutcome(bool(report.passed[0]), report.explain(0)))
            same.append(mine)
            other.append(theirs)
    finally:
        close = getattr(simulator, "close", None)
        if callable(close):
            close()
    return same, other


def transfer_gap(bench_dir: Path, engine: str, registry: Registry, methods: list[str] | None = None) -> TransferGap:
    """Re-execute every trajectory of the bench in ``bench_dir`` in ``engine`` (see the module
    docstring); writes ``transfer_<engine>.json`` and ``.md`` there. ``methods`` orders the
    columns (default: the bench's ``results.json`` order, then any other run folders)."""
    bench_dir = Path(bench_dir)
    if engine not in registry.names(Kind.SIMULATOR):
        raise BadInputError(f"no simulator plugin named '{engine}'",
                            f"installed simulators: {', '.join(sorted(registry.names(Kind.SIMULATOR)))}")
    tasks: dict[str, dict[str, MethodGap]] = {}
    pooled: dict[str, tuple[list[list[RunOutcome]], list[list[RunOutcome]]]] = {}
    results = bench_dir / "results.json"
    bench = json.loads(results.read_text(encoding="utf-8")) if results.is_file() else {}
    task_dirs = sorted(p for p in bench_dir.iterdir() if p.is_dir()) if bench_dir.is_dir() else []
    order = list(bench.get("results", {}))
    task_dirs.sort(key=lambda p: (order.index(p.name) if p.name in order else len(order), p.name))
    for task_dir in task_dirs:
        for run_dir in sorted(p for p in task_dir.iterdir() if (p / "spec.yaml").is_file()):
            same, other = reexecute_run(registry, run_dir, engine)
            if not same:
                continue
            tasks.setdefault(task_dir.name, {})[run_dir.name] = MethodGap(summarize(same, task_dir.name),
                                                                           summarize(other, task_dir.name))
            both = pooled.setdefault(run_dir.name, ([], []))
            both[0].extend(same)
            both[1].extend(other)
    if not tasks:
        raise BadInputError(f"{bench_dir}: no bench run folders (<task>/<method>/spec.yaml) to re-execute",
                            "run caster bench into this folder first")
    if methods is None:
        listed = bench.get("methods", [])
        methods = [m for m in listed if m in pooled] + sorted(m for m in pooled if m not in listed)
    overall = {m: MethodGap(summarize(pooled[m][0]), summarize(pooled[m][1])) for m in methods if m in pooled}
    result = TransferGap(engine, tuple(m for m in methods if m in pooled), tasks, overall)
    json_path, md_path = bench_dir / f"transfer_{engine}.json", bench_dir / f"transfer_{engine}.md"
    json_path.write_text(json.dumps(result.to_dict(), indent=2) + "\n", encoding="utf-8")
    md_path.write_text(result.markdown(), encoding="utf-8")
    return TransferGap(result.engine, result.methods, result.tasks, result.overall, (json_path, md_path))
