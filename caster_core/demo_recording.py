"""Recording demonstrations: a Domain's scripted teleoperator run in a physics twin.

:func:`record_demos` lays out each seed's scene with the domain, runs its scripted
teleoperator for the seed's demonstration goal in that variant in the simulator (capability
``record``: friction grasps, nothing welded), checks the goal's success predicate on the
rollout and writes one demonstration folder per seed (``OUT/seed_XXXX``, format in
:mod:`caster_core.demos`). A demonstration whose goal fails in the twin is not written.
Folders that are already whole are kept unless ``overwrite``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from caster_core.errors import BadInputError
from caster_core.plugin import Kind

__all__ = ["record_demos"]


def record_demos(registry: Any, domain: str, seeds: Sequence[int], out: Path, *, variant: str | None = None, goal: str | None = None,
                 simulator: str = "mujoco", cameras: Sequence[str] | None = None, stride: int = 4, overwrite: bool = False,
                 echo: Callable[[str], None] = print) -> dict[str, Any]:
    """One demonstration per seed of ``domain`` into ``out`` (module docstring); returns the
    seeds ``written``, ``kept`` and ``failed`` with the wall time. ``cameras`` default to all
    of the scene's; camera frames every ``stride`` clock frames."""
    from caster_core.demos import DEMO_FILE, Demonstration, DemoTruth, save_demo
    from caster_core.environment import environment_report
    from caster_core.predicates import evaluate_rollout

    seed_list = list(seeds)
    the_domain = registry.create(Kind.DOMAIN, domain)
    variant = variant or the_domain.variants()[0]
    if variant not in the_domain.variants():
        raise BadInputError(f"domain '{domain}' has no variant '{variant}'", f"variants: {', '.join(the_domain.variants())}")
    sim_spec = registry.get(Kind.SIMULATOR, simulator)
    if "record" not in sim_spec.capabilities:
        raise BadInputError(f"simulator '{simulator}' cannot record demonstrations (no capability `record`)", "use --simulator mujoco")
    twin = sim_spec.create(None)
    written, kept, failed = [], [], []
    start = time.perf_counter()
    for k, seed in enumerate(seed_list, start=1):
        folder = out / f"seed_{seed:04d}"
        if (folder / DEMO_FILE).is_file() and not overwrite:
            kept.append(seed)
            continue
        wanted = goal or the_domain.demonstration_goal(seed, variant)
        task = the_domain.task(seed, variant, wanted)
        names = [c.name for c in task.scene.cameras] if cameras is None else list(cameras)
        unknown = sorted(set(names) - {c.name for c in task.scene.cameras})
        if unknown:
            raise BadInputError(f"--cameras: the scene has no camera {unknown}", f"cameras: {', '.join(c.name for c in task.scene.cameras)}")
        t0 = time.perf_counter()
        joint_targets, gripper_targets, segments = the_domain.script(task, wanted)
        twin.load(task.scene)
        recording = twin.record(joint_targets, gripper_targets, task.clock.fps, names, stride)
        report = evaluate_rollout(task.success, task, recording.rollout) if task.success is not None else None
        if report is not None and not bool(report.passed[0]):
            failed.append(seed)
            echo(f"[{k}/{len(seed_list)}] seed {seed}: {wanted} failed in the twin, not written: {report.explain(0)}")
            continue
        rollout = recording.rollout
        demo = Demonstration(
            domain=domain, seed=seed, goal=wanted, task=task, fps=task.clock.fps,
            joint_positions=rollout.joint_positions[0], joint_torques=recording.joint_torques,
            gripper_width=recording.gripper_width, ee_poses=rollout.ee_poses[0],
            joint_targets=joint_targets, gripper_targets=gripper_targets, cameras=recording.cameras,
            provenance={"variant": variant, "simulator": simulator, "stride": stride, "environment": environment_report(),
                        "script_segments": [s.key for s in segments]},
        )
        truth = DemoTruth(rollout.object_names, rollout.object_poses[0], recording.segmentation, recording.labels_order, segments)
        save_demo(folder, demo, truth)
        written.append(seed)
        echo(f"[{k}/{len(seed_list)}] seed {seed}: {wanted} recorded in {time.perf_counter() - t0:.1f} s -> {folder}")
    summary = {"domain": domain, "variant": variant, "out": str(out), "written": written, "kept": kept, "failed": failed,
               "wall_s": round(time.perf_counter() - start, 1)}
    return summary
