"""Learning a closed-loop policy from demonstrations, the folder that holds it, and one bench
trial of it in the twin.

:func:`train_policy` fits a :class:`~caster_core.protocols.Policy` plugin on every
demonstration under a folder and writes to the policy folder:

- ``policy.bin``: the fitted policy (its plugin's ``save``);
- ``policy.json`` (:data:`POLICY_FILE`): the plugin and its settings, the demonstrations
  (folders, domain, seeds: a bench refuses trial layouts a demonstration used), the seed, timings;
- ``checkpoints/``: the plugin's checkpoints (a second run resumes from them).

:func:`load_policy` reads such a folder back; :func:`policy_trial` runs one layout's goal
closed loop (:func:`caster_core.closed_loop.run_policy`) and writes its ``result.json``; for a
policy made of skills, :func:`first_skeleton` says which of its skills to run for a goal.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from caster_core.demos import demo_folders, load_demo
from caster_core.errors import BadInputError
from caster_core.plugin import Kind
from caster_core.specs import TaskSpec

__all__ = ["POLICY_FILE", "first_skeleton", "load_policy", "policy_trial", "train_policy"]

POLICY_FILE = "policy.json"
POLICY_BIN = "policy.bin"


def train_policy(registry: Any, demos: Path, out: Path, *, policy: str = "dp3_policy", settings: Mapping[str, Any] | None = None,
                 seed: int = 0, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Fit the Policy plugin ``policy`` (config ``settings``) on the demonstrations under
    ``demos`` into ``out`` (module docstring); returns the ``policy.json`` record. ``echo``
    gets a line per demonstration loaded and per 500 training iterations."""
    settings = dict(settings or {})
    model = registry.create(Kind.POLICY, policy, settings)
    folders = demo_folders(demos)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    loaded = []
    for k, folder in enumerate(folders, start=1):
        loaded.append(load_demo(folder))
        echo(f"[{k}/{len(folders)}] {folder}: {loaded[-1].goal}, {loaded[-1].num_frames} frames")
    load_s = time.perf_counter() - started

    def progress(report: Mapping[str, Any]) -> None:
        if int(report.get("iteration", 0)) % 500 == 0 or report.get("iteration") == report.get("iterations"):
            echo(f"  {report.get('policy', '')}: {report.get('iteration')}/{report.get('iterations')} loss {float(report.get('loss', float('nan'))):.4f}"
                 f" ({float(report.get('elapsed_s', 0.0)):.0f} s)")

    t0 = time.perf_counter()
    model.fit(loaded, seed, out / "checkpoints", progress)
    fit_s = time.perf_counter() - t0
    model.save(out / POLICY_BIN)
    record = {"format": 1, "plugin": {"name": policy, "config": settings}, "seed": seed,
              "demos": [str(f) for f in folders], "domains": sorted({d.domain for d in loaded}),
              "demo_seeds": sorted({int(d.seed) for d in loaded}),
              "timings": {"load_s": round(load_s, 1), "fit_s": round(fit_s, 1)}}
    learned = getattr(model, "policies", None)
    if callable(learned):
        record["policies"] = list(learned())
    (out / POLICY_FILE).write_text(json.dumps(record, indent=1))
    return record


def load_policy(registry: Any, folder: Path, overrides: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], Any]:
    """``policy.json`` and the policy it names, loaded from ``folder``; ``overrides`` change
    config fields that do not change what was learned (how it runs: threads, device, ...;
    the plugin's ``load`` refuses others)."""
    path = folder / POLICY_FILE
    if not path.is_file():
        raise BadInputError(f"{folder}: no {POLICY_FILE}", "train a policy first: caster policy train DEMOS --out FOLDER")
    record = json.loads(path.read_text())
    plugin = record["plugin"]
    policy = registry.create(Kind.POLICY, plugin["name"], {**plugin["config"], **dict(overrides or {})})
    policy.load(folder / POLICY_BIN)
    return record, policy


def policy_trial(task: TaskSpec, goal: str, *, twin: Any, policy: Any, seed: int, out: Path, video: bool = False,
                 control_every_frames: int = 8, skills: Sequence[str] | None = ()) -> dict[str, Any]:
    """Run ``policy`` closed loop on ``task`` (the layout with ``goal``'s success predicate),
    write ``out/result.json`` (and ``out/rollout.mp4`` with ``video``) and return the result:
    the episode's report (:func:`caster_core.closed_loop.run_policy`) with the task, goal,
    seed and the skills run; parts named by their goal atoms where there is one per atom.
    ``skills`` None (no skeleton for a policy made of skills): nothing runs, the trial fails
    with ``found`` false."""
    from caster_core.closed_loop import run_policy
    from caster_core.planning import parse_goal
    from caster_core.stack import RESULT_FILE

    out.mkdir(parents=True, exist_ok=True)
    if skills is None:
        result = {"task": task.name, "goal": goal, "seed": seed, "skills": None, "found": False, "success": False,
                  "reason": "no skeleton of the policy's skills for the goal", "partial": 0.0, "parts": [], "wall_s": 0.0}
        (out / RESULT_FILE).write_text(json.dumps(result, indent=1))
        return result
    episode = run_policy(task, twin, policy, control_every_frames=control_every_frames, seed=seed, skills=skills,
                         video=out / "rollout.mp4" if video else None)
    result: dict[str, Any] = {"task": task.name, "goal": goal, "seed": seed, "skills": list(skills), **episode.report}
    atoms = parse_goal(goal)
    if len(result["parts"]) == len(atoms):
        result["parts"] = [{**part, "atom": str(atom)} for part, atom in zip(result["parts"], atoms)]
    result["wall_s"] = result["cost"]["wall_s"]
    (out / RESULT_FILE).write_text(json.dumps(result, indent=1))
    return result


def first_skeleton(registry: Any, skills: Sequence[str], task: TaskSpec, goal: str, proposer: str = "enumerate") -> tuple[str, ...] | None:
    """The learned skill keys (``skills``) of the SkeletonProposer ``proposer``'s first skeleton
    for ``goal`` in ``task``'s scene, each scene call replaced by the learned key it runs (a
    call on a look-alike runs the key learned on the original,
    :class:`~caster_core.skill_planning.SkillLibrary`); None where it proposes none."""
    from caster_core.planning import PlanningProblem
    from caster_core.skill_planning import SkillLibrary

    library = SkillLibrary.on(task.scene, None, None, {key: {} for key in skills})
    problem = PlanningProblem(goal, library.calls, task.object_descriptions())
    found = registry.create(Kind.SKELETON_PROPOSER, proposer).propose(problem, (), 1)
    return tuple(library.grounding[call] for call in found[0]) if found else None
