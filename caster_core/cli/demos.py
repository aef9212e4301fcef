"""``caster demos``: record scripted teleoperations of a Domain in a physics twin.

``caster demos record DOMAIN --seeds 0-19 --out DIR`` lays out each seed's scene with the
domain, runs its scripted teleoperator for the seed's demonstration goal in that variant in
the simulator (capability ``record``: friction grasps, nothing welded), checks the goal's
success predicate on the rollout and writes one demonstration folder per seed
(``DIR/seed_XXXX``, format in :mod:`caster_core.demos`). A demonstration whose goal fails in
the twin is not written; the command then exits 1 after the others. Folders that are already
whole are kept (``--overwrite`` records them again). The last line printed is one JSON object.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds
from caster_core.errors import BadInputError
from caster_core.plugin import Kind

app = typer.Typer(help="Record demonstrations of a domain's goals in the twin.", no_args_is_help=True)


@app.command("record")
def record(
    ctx: typer.Context,
    domain: str = typer.Argument(..., help="An installed domain (`caster plugins list` shows them), e.g. mug_tree.", show_default=False),
    seeds: str = typer.Option("0-19", "--seeds", help="Layout seeds, e.g. 0-19 or 0,3,5-9."),
    out: Path = typer.Option(None, "--out", help="Output folder (default: demos/DOMAIN)."),
    variant: str = typer.Option(None, "--variant", help="Layout family (default: the domain's first)."),
    goal: str = typer.Option(None, "--goal", help="Demonstrate this goal in every layout (default: each seed's demonstration goal)."),
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin with capability `record`."),
    cameras: str = typer.Option(None, "--cameras", help="Comma-separated scene cameras (default: all of the scene's)."),
    stride: int = typer.Option(4, "--stride", min=1, help="Record camera frames every STRIDE clock frames."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Record seeds whose folder is already whole again."),
) -> None:
    """Record one demonstration per seed."""
    from caster_core.demos import DEMO_FILE, Demonstration, DemoTruth, save_demo
    from caster_core.environment import environment_report
    from caster_core.predicates import evaluate_rollout

    registry = state(ctx).registry
    seed_list = parse_seeds(seeds)
    the_domain = registry.create(Kind.DOMAIN, domain)
    variant = variant or the_domain.variants()[0]
    if variant not in the_domain.variants():
        raise BadInputError(f"domain '{domain}' has no variant '{variant}'", f"variants: {', '.join(the_domain.variants())}")
    sim_spec = registry.get(Kind.SIMULATOR, simulator)
    if "record" not in sim_spec.capabilities:
        raise BadInputError(f"simulator '{simulator}' cannot record demonstrations (no capability `record`)", "use --simulator mujoco")
    twin = sim_spec.create(None)
    out = out or Path("demos") / domain
    written, kept, failed = [], [], []
    start = time.perf_counter()
    for k, seed in enumerate(seed_list, start=1):
        folder = out / f"seed_{seed:04d}"
        if (folder / DEMO_FILE).is_file() and not overwrite:
            kept.append(seed)
            continue
        wanted = goal or the_domain.demonstration_goal(seed, variant)
        task = the_domain.task(seed, variant, wanted)
        names = [c.name for c in task.scene.cameras] if cameras is None else [c.strip() for c in cameras.split(",") if c.strip()]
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
            typer.echo(f"[{k}/{len(seed_list)}] seed {seed}: {wanted} failed in the twin, not written: {report.explain(0)}", err=True)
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
        typer.echo(f"[{k}/{len(seed_list)}] seed {seed}: {wanted} recorded in {time.perf_counter() - t0:.1f} s -> {folder}", err=True)
    summary = {"domain": domain, "variant": variant, "out": str(out), "written": written, "kept": kept, "failed": failed,
               "wall_s": round(time.perf_counter() - start, 1)}
    typer.echo(json.dumps(summary))
    if failed:
        raise typer.Exit(1)
