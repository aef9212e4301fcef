"""STACK trials: plan a goal with learned skills, judge the plan once in the twin, and count
trials into a table.

:func:`run_trial` is one layout: the scene segmented (:class:`SkillScene.of_task
<caster_core.skill_planning.SkillScene>`), the learned skills grounded on it
(:class:`~caster_core.skill_planning.SkillLibrary`), a Planner with a SkeletonProposer and a
TransitPlanner, then the plan rolled out open loop (:func:`caster_core.skill_execution.execute_plan`).
Without a plan, the planner's best partial plan (the most goal atoms) runs, for partial
success. It writes ``plan.json`` (the plan, every skeleton tried, the search tree),
``tree.png`` (the tree, :func:`caster_core.plots.search_tree_picture`) and ``result.json`` to
the trial's folder.

:func:`run_bench` runs trials per (variant, seed) into ``OUT/VARIANT/seed_SEED/``, keeps those
already written when resumed, and counts them into ``summary.json`` and ``table.md``;
:func:`wilson_interval` gives the 95 % interval of a success count.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, get_args

from caster_core.errors import BadInputError
from caster_core.planning import PlanningProblem, ReplanMode, SymbolicDomain
from caster_core.plots import save_png, search_tree_picture
from caster_core.skill_execution import execute_plan
from caster_core.skill_planning import REJECTED, SkillLibrary, SkillScene
from caster_core.specs import TaskSpec

__all__ = ["BENCH_FILE", "REPLAN_MODES", "RESULT_FILE", "write_plan", "bench_summary", "bench_table", "run_bench", "run_trial", "wilson_interval"]

RESULT_FILE = "result.json"
REPLAN_MODES: tuple[str, ...] = get_args(ReplanMode)
BENCH_FILE = "bench.json"


def run_trial(task: TaskSpec, goal: str, *, twin: Any, segmenter: Any, record: Mapping[str, Any], sampler: Any, effects: Any,
              planner: Any, proposer: Any, transit: Any, seed: int, out: Path, video: bool = False,
              symbols: Callable[[TaskSpec, Mapping[str, Any]], SymbolicDomain] | None = None, replan: ReplanMode = "off") -> dict[str, Any]:
    """Plan ``goal`` in ``task``'s layout and judge the plan in the twin; the result is
    written to ``out`` (module docstring) and returned. ``symbols`` (a Domain's) gives the
    problem its symbolic description from the entities' poses at the start; ``replan``
    (``hand_empty`` or ``skill``) runs the plan with replanning every time the hand is empty
    or after every skill (:func:`caster_core.replanning.run_replanning`) instead of open loop
    (``off``)."""
    if replan not in REPLAN_MODES:
        raise BadInputError(f"replan {replan!r} is not one of {', '.join(REPLAN_MODES)}", "off runs the plan open loop")
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    library = SkillLibrary.on(task.scene, sampler, effects, record["skills"])
    if replan != "off":
        from caster_core.replanning import run_replanning

        result = {"task": task.name, "goal": goal, "seed": seed}
        result.update(run_replanning(task, goal, twin=twin, segmenter=segmenter, library=library, planner=planner, proposer=proposer,
                                     transit=transit, seed=seed, out=out, video=video, symbols=symbols,
                                     every=replan))
        result["wall_s"] = round(time.perf_counter() - started, 2)
        (out / RESULT_FILE).write_text(json.dumps(result, indent=1))
        return result
    scene = SkillScene.of_task(task, twin, segmenter, seed=seed)
    problem = PlanningProblem(goal, library.calls, task.object_descriptions(), symbols(task, scene.poses_W) if symbols else None)
    plan = planner.plan(problem, scene, library, proposer, transit, seed)
    plan_s = time.perf_counter() - started
    write_plan(out, goal, problem, plan, f"{task.name}: {goal}")
    result: dict[str, Any] = {"task": task.name, "goal": goal, "seed": seed, "found": plan.found, "plan_reason": plan.reason,
                              "plan_s": round(plan_s, 2), "skeletons_tried": len(plan.skeletons), "nodes": len(plan.tree),
                              "rejected": plan.rejections(),
                              "backtracked": len(plan.skeletons) > 1 or any(n.status in REJECTED for n in plan.tree)}
    run = plan.steps or plan.partial
    if run:
        result.update(execute_plan(task, run, twin, video=out / "rollout.mp4" if video else None))
        if len(result["parts"]) == len(problem.atoms):  # one part per atom, in the goal's order
            result["parts"] = [{**part, "atom": str(atom)} for part, atom in zip(result["parts"], problem.atoms)]
        if not plan.found:
            result["reason"] = f"no plan ({plan.reason}); the best partial plan ran: {result['reason']}"
    else:
        result.update({"success": False, "reason": f"no plan: {plan.reason}", "partial": 0.0, "parts": []})
    result["wall_s"] = round(time.perf_counter() - started, 2)
    (out / RESULT_FILE).write_text(json.dumps(result, indent=1))
    return result


def write_plan(folder: Path, goal: str, problem: PlanningProblem, plan: Any, title: str) -> None:
    """``folder/plan.json`` (the goal, the problem's symbolic facts, :meth:`Plan.to_json
    <caster_core.skill_planning.Plan.to_json>`) and ``folder/tree.png`` (the search tree, the
    solution or best partial path thick)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plan.json").write_text(json.dumps({"goal": goal, "facts": list(problem.symbols.facts) if problem.symbols else None,
                                                  **plan.to_json()}, indent=1))
    save_png(folder / "tree.png", search_tree_picture(plan.tree, plan.solution or plan.partial_solution, title=title))


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (95 % for ``z`` = 1.96) of a share ``successes / trials``."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


Trial = Callable[[int, str, Path, bool], dict[str, Any]]
"""One trial: ``(seed, variant, folder, video) -> result`` (a :data:`RESULT_FILE`'s content)."""


def run_bench(config: Mapping[str, Any], make_trial: Callable[[], Trial], out: Path, *, resume: bool = False, videos: int = 1,
              echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Every trial of ``config`` (``variants``, ``seeds``, ``method``, ``plugins``, ``settings``
    and whatever else names the configuration) run by the trial that ``make_trial`` builds
    (built only once the folder is known to be usable), into ``out``; rollout videos for the
    first ``videos`` seeds per variant. ``out/bench.json`` holds ``config``: a resumed bench
    must have the same, and keeps the trials already written. Writes and returns the summary
    (:func:`bench_summary`), and writes ``table.md`` (:func:`bench_table`)."""
    from caster_core.errors import BadInputError

    config = json.loads(json.dumps(config))
    bench_file = out / BENCH_FILE
    if bench_file.is_file():
        if not resume:
            raise BadInputError(f"{out} already holds a bench", "pass --resume to continue it, or choose another --out")
        before = json.loads(bench_file.read_text())
        if before != config:
            changed = sorted(k for k in set(config) | set(before) if before.get(k) != config.get(k))
            raise BadInputError(f"--resume: {out} was run with other {', '.join(changed)}", "resume with the same options, or choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise BadInputError(f"{out} is not empty and holds no bench", "choose an empty or new --out")
    trial = make_trial()
    out.mkdir(parents=True, exist_ok=True)
    bench_file.write_text(json.dumps(config, indent=1))
    results: dict[str, list[dict[str, Any]]] = {}
    total, done = len(config["variants"]) * len(config["seeds"]), 0
    started = time.perf_counter()
    for v in config["variants"]:
        for k, seed in enumerate(config["seeds"]):
            done += 1
            folder = out / v / f"seed_{seed:04d}"
            if (folder / RESULT_FILE).is_file():
                result = json.loads((folder / RESULT_FILE).read_text())
                echo(f"[{done}/{total}] {v} seed {seed}: kept")
            else:
                result = trial(seed, v, folder, k < videos)
                planned = f", planned in {result['plan_s']:.0f} s" if "plan_s" in result else ""
                echo(f"[{done}/{total}] {v} seed {seed}: {'success' if result['success'] else 'failure'}"
                     f" (partial {result['partial']:.2f}{planned}): {result['reason'][:160]}")
            results.setdefault(v, []).append(result)
    summary = bench_summary(config, results, round(time.perf_counter() - started, 1))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "table.md").write_text(bench_table(summary))
    return summary


def bench_summary(config: Mapping[str, Any], results: Mapping[str, list[dict[str, Any]]], wall_s: float) -> dict[str, Any]:
    """Per variant: successes, trials, the 95 % interval, mean partial success, planning time
    (where trials plan), backtracks, and the failures counted by why."""
    variants = {}
    for v, rows in results.items():
        wins = sum(bool(r["success"]) for r in rows)
        failures: dict[str, int] = {}
        for r in rows:
            if r["success"]:
                continue
            if not r.get("found", True):
                key = "no plan"
            else:
                missed = [p.get("atom", p["part"]) for p in r.get("parts", []) if not p["holds"]]
                key = "execution: " + (", ".join(missed) if missed else r["reason"].split(";")[0][:80])
            failures[key] = failures.get(key, 0) + 1
        planned = [r["plan_s"] for r in rows if "plan_s" in r]
        variants[v] = {"successes": wins, "trials": len(rows), "interval95": [round(x, 3) for x in wilson_interval(wins, len(rows))],
                       "partial": round(sum(float(r["partial"]) for r in rows) / max(1, len(rows)), 3),
                       "plan_s_mean": round(sum(planned) / len(planned), 1) if planned else None,
                       "plan_s_max": round(max(planned), 1) if planned else None,
                       "backtracked": sum(bool(r.get("backtracked")) for r in rows), "failures": failures,
                       "seeds": [r["seed"] for r in rows]}
    return {"method": config["method"], "plugins": config["plugins"], "settings": config["settings"], "variants": variants, "wall_s": wall_s}


def bench_table(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown: one row of counts with intervals and partial success, then
    the failures per variant."""
    variants = summary["variants"]
    head = "| method | " + " | ".join(variants) + " |\n|---|" + "---|" * len(variants) + "\n"
    counts = "| " + summary["method"] + " | " + " | ".join(
        f"{s['successes']} / {s['trials']} ({s['interval95'][0]:.2f}-{s['interval95'][1]:.2f}), partial {s['partial']:.2f}"
        for s in variants.values()) + " |\n"
    lines = [head + counts, "", "Failures:"]
    for v, s in variants.items():
        for why, n in sorted(s["failures"].items(), key=lambda item: -item[1]):
            lines.append(f"- {v}: {n} x {why}")
    return "\n".join(lines) + "\n"
