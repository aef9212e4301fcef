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

:func:`wilson_interval` gives the 95 % interval of a success count.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from caster_core.planning import PlanningProblem, SymbolicDomain
from caster_core.plots import save_png, search_tree_picture
from caster_core.skill_execution import execute_plan
from caster_core.skill_planning import REJECTED, SkillLibrary, SkillScene
from caster_core.specs import TaskSpec

__all__ = ["RESULT_FILE", "run_trial", "wilson_interval"]

RESULT_FILE = "result.json"


def run_trial(task: TaskSpec, goal: str, *, twin: Any, segmenter: Any, record: Mapping[str, Any], sampler: Any, effects: Any,
              planner: Any, proposer: Any, transit: Any, seed: int, out: Path, video: bool = False,
              symbols: Callable[[TaskSpec, Mapping[str, Any]], SymbolicDomain] | None = None) -> dict[str, Any]:
    """Plan ``goal`` in ``task``'s layout and judge the plan in the twin; the result is
    written to ``out`` (module docstring) and returned. ``symbols`` (a Domain's) gives the
    problem its symbolic description from the entities' poses at the start."""
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    scene = SkillScene.of_task(task, twin, segmenter, seed=seed)
    library = SkillLibrary.on(task.scene, sampler, effects, record["skills"])
    problem = PlanningProblem(goal, library.calls, task.object_descriptions(), symbols(task, scene.poses_W) if symbols else None)
    plan = planner.plan(problem, scene, library, proposer, transit, seed)
    plan_s = time.perf_counter() - started
    (out / "plan.json").write_text(json.dumps({"goal": goal, "facts": list(problem.symbols.facts) if problem.symbols else None,
                                               **plan.to_json()}, indent=1))
    save_png(out / "tree.png", search_tree_picture(plan.tree, plan.solution or plan.partial_solution, title=f"{task.name}: {goal}"))
    result: dict[str, Any] = {"task": task.name, "goal": goal, "seed": seed, "found": plan.found, "plan_reason": plan.reason,
                              "plan_s": round(plan_s, 2), "skeletons_tried": len(plan.skeletons), "nodes": len(plan.tree),
                              "rejected": {s: sum(1 for n in plan.tree if n.status == s) for s in REJECTED},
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


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (95 % for ``z`` = 1.96) of a share ``successes / trials``."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)
