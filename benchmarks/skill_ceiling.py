"""The execution ceiling of learned skills: how many held-out goals `caster skills evaluate`'s
execution reaches when each skill's sampler is perfect.

For every demonstration under ``DEMOS`` (record them on the held-out layouts with
``caster demos record mug_tree --seeds 1000-1019 --out DEMOS``), the demonstration is cut and
extracted exactly as ``caster skills train`` does (``contact`` segments, ``colour_depth``
points, ``--horizon`` rows per skill), and ``caster_core.skill_execution.run_goal`` runs the
layout's goal with an oracle in place of the learned models: its sampler returns the layout's
own demonstrated rows, its effect model the layout's own effect labels. What fails then fails
in execution (``H`` waypoints, the kinematic check, the retiming, open loop), not in learning.

Prints one line per layout, then as its last line one JSON object.

    MUJOCO_GL=egl .venv/bin/python benchmarks/skill_ceiling.py DEMOS [--horizon 32]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from caster_core.demos import demo_folders, load_demo
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.skill_data import ExtractionSettings, examples_from_demo
from caster_core.skill_execution import run_goal, skill_table
from caster_core.skills import SkillExample, SkillQuery


class DemonstrationOracle:
    """Sampler and effect model in one: every sample is the layout's own demonstrated rows."""

    def __init__(self, examples: list[SkillExample]) -> None:
        self._examples = {e.skill: e for e in examples}

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> np.ndarray:
        return np.repeat(self._examples[query.skill].actions[None], num_samples, axis=0)

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> np.ndarray:
        return np.repeat(self._examples[query.skill].effects[None], num_samples, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demos", type=Path, help="demonstrations recorded on held-out layouts")
    parser.add_argument("--horizon", type=int, default=32)
    args = parser.parse_args()

    registry = Registry.discover()
    cutter = registry.create(Kind.TEMPORAL_SEGMENTER, "contact")
    masker = registry.create(Kind.SEGMENTER, "colour_depth")
    twin = registry.create(Kind.SIMULATOR, "mujoco")
    results = []
    began = time.perf_counter()
    for folder in demo_folders(args.demos):
        demo = load_demo(folder)
        segments = cutter.segment(demo, demo.task.object_descriptions())
        examples = [d.example for d in examples_from_demo(demo, segments, masker, ExtractionSettings(horizon=args.horizon))]
        record = {"skills": skill_table(examples)}
        oracle = DemonstrationOracle(examples)
        result = run_goal(demo.task, demo.goal, twin, masker, oracle, oracle, record, samples=1, seed=demo.seed)
        results.append({"domain": demo.domain, "seed": demo.seed, "goal": demo.goal, "success": bool(result["success"]), "reason": result["reason"]})
        print(f"{demo.domain} seed {demo.seed}: {demo.goal}: {'success' if result['success'] else result['reason']}", flush=True)
    successes = sum(r["success"] for r in results)
    print(json.dumps({
        "benchmark": "skill_ceiling", "demos": str(args.demos), "domains": sorted({r["domain"] for r in results}), "horizon": args.horizon,
        "layouts": len(results), "successes": successes, "failed_seeds": [r["seed"] for r in results if not r["success"]],
        "wall_s": round(time.perf_counter() - began, 1), "machine": platform.processor() or platform.machine(),
    }))


if __name__ == "__main__":
    main()
