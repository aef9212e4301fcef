"""How many layouts a Domain's scripted teleoperator solves: for each variant and seed, the
seed's demonstration goal in that variant (``demonstration_goal(seed, variant)``), its script
rolled out in the twin and judged by the goal's success predicate. The same check as
``caster demos record`` without the recording (no cameras, nothing written), so held-out seed
ranges are cheap to measure.

Prints each failure, one line per variant, then as its last line one JSON object.

    MUJOCO_GL=egl .venv/bin/python benchmarks/domain_scripts.py cabinet --variants sc,gc,lh --seeds 1000-1039
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from caster_core.cli.videos import parse_seeds
from caster_core.errors import CasterError
from caster_core.plugin import Kind
from caster_core.predicates import evaluate_rollout
from caster_core.registry import Registry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("domain", help="an installed domain, e.g. cabinet")
    parser.add_argument("--variants", default=None, help="comma-separated variants (default: all of the domain's)")
    parser.add_argument("--seeds", default="0-19", help="layout seeds, e.g. 0-19 or 1000-1039")
    parser.add_argument("--simulator", default="mujoco")
    args = parser.parse_args()

    registry = Registry.discover()
    domain = registry.create(Kind.DOMAIN, args.domain)
    twin = registry.create(Kind.SIMULATOR, args.simulator)
    variants = args.variants.split(",") if args.variants else list(domain.variants())
    seeds = parse_seeds(args.seeds)
    summary: dict[str, object] = {"domain": args.domain, "seeds": args.seeds, "machine": platform.processor() or platform.machine()}
    for variant in variants:
        began, passed, failed = time.perf_counter(), 0, []
        for seed in seeds:
            goal = domain.demonstration_goal(seed, variant)
            task = domain.task(seed, variant, goal)
            try:
                q, g, _ = domain.script(task, goal)
            except CasterError as exc:
                failed.append(seed)
                print(f"{variant} seed {seed}: {goal}: no script: {exc}")
                continue
            twin.load(task.scene)
            report = evaluate_rollout(task.success, task, twin.rollout(q[None], g[None], task.clock.fps))
            if bool(report.passed[0]):
                passed += 1
            else:
                failed.append(seed)
                print(f"{variant} seed {seed}: {goal}: {report.explain(0)}")
        wall = time.perf_counter() - began
        print(f"{variant}: {passed} of {len(seeds)} in {wall:.0f} s")
        summary[variant] = {"passed": passed, "of": len(seeds), "failed": failed, "wall_s": round(wall, 1)}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
