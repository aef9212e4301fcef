"""Whether several mugs hang together on the mug tree: per layout, the scripted teleoperator's
goal with every mug of the layout on its own peg (the short mugs on the low pegs, the tall mugs
on the high ones, :data:`PEG_OF`), in ``ORDER``, rolled out in the twin and judged by the goal's
success predicate (full success) and by each atom's ``hung`` alone (the share of mugs hung).

Prints one line per layout (and what failed), one line per variant, then as its last line one
JSON object of the figures. ``--video DIR`` also records the front camera of each failed layout
to ``DIR/VARIANT_SEED.mp4`` (every 2nd frame).

    MUJOCO_GL=egl .venv/bin/python benchmarks/mug_tree_multi.py --variants lh,sc --seeds 5000-5009
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from caster_core.cli.videos import parse_seeds
from caster_core.errors import CasterError
from caster_core.plugin import Kind
from caster_core.predicates import evaluate_rollout
from caster_core.registry import Registry
from caster_core.videofile import write_mp4
from caster_tasks.domains.mug_tree import MugTreeDomain, mug_names

PEG_OF = {"mug_short": "peg_low_1", "mug_short_2": "peg_low_2", "mug_tall": "peg_high_1", "mug_tall_2": "peg_high_2"}
"""Which peg each mug goes on."""
ORDER = ("mug_short", "mug_tall", "mug_short_2", "mug_tall_2")
"""The order the script hangs them in (the mugs of the variant, in this order)."""


def scripted_goal(variant: str) -> str:
    mugs = [m for m in ORDER if m in mug_names(variant)]
    return " & ".join(f"hang({m}, {PEG_OF[m]})" for m in mugs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="lh,sc", help="comma-separated variants")
    parser.add_argument("--seeds", default="5000-5009", help="layout seeds, e.g. 5000-5009")
    parser.add_argument("--simulator", default="mujoco")
    parser.add_argument("--video", type=Path, default=None, help="a folder for videos of the failed layouts")
    args = parser.parse_args()

    registry = Registry.discover()
    domain = MugTreeDomain()
    twin = registry.create(Kind.SIMULATOR, args.simulator)
    seeds = parse_seeds(args.seeds)
    summary: dict[str, object] = {"seeds": args.seeds, "machine": platform.processor() or platform.machine()}
    for variant in args.variants.split(","):
        goal = scripted_goal(variant)
        atoms = goal.split(" & ")
        began, full, hung, failed = time.perf_counter(), 0, {a: 0 for a in atoms}, []
        for seed in seeds:
            task = domain.task(seed, variant, goal)
            try:
                q, g, _ = domain.script(task, goal)
            except CasterError as exc:
                failed.append(seed)
                print(f"{variant} seed {seed}: no script: {exc}")
                continue
            twin.load(task.scene)
            if args.video is not None:
                recording = twin.record(q, g, task.clock.fps, ["front"], 2)
                rollout = recording.rollout
            else:
                rollout = twin.rollout(q[None], g[None], task.clock.fps)
            report = evaluate_rollout(task.success, task, rollout)
            assert task.success is not None and task.success.type == "all"
            per_atom = [bool(evaluate_rollout(task.success.of[k], task, rollout).passed[0]) for k in range(len(atoms))]
            for atom, ok in zip(atoms, per_atom):
                hung[atom] += ok
            passed = bool(report.passed[0])
            full += passed
            print(f"{variant} seed {seed}: {'passed' if passed else 'FAILED'}, {sum(per_atom)} of {len(atoms)} hung"
                  + ("" if passed else f": {report.explain(0)}"))
            if not passed:
                failed.append(seed)
                if args.video is not None:
                    args.video.mkdir(parents=True, exist_ok=True)
                    write_mp4(args.video / f"{variant}_{seed}.mp4", recording.cameras[0].rgb, task.clock.fps / 2)
        wall = time.perf_counter() - began
        share = sum(hung.values()) / (len(atoms) * len(seeds))
        print(f"{variant}: {full} of {len(seeds)} full successes, {100 * share:.0f} % of mugs hung, in {wall:.0f} s")
        summary[variant] = {"goal": goal, "full": full, "of": len(seeds), "mugs_hung_share": round(share, 3),
                            "hung_per_atom": hung, "failed": failed, "wall_s": round(wall, 1)}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
