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
from pathlib import Path

import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds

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
    from caster_core.demo_recording import record_demos

    names = None if cameras is None else [c.strip() for c in cameras.split(",") if c.strip()]
    summary = record_demos(state(ctx).registry, domain, parse_seeds(seeds), out or Path("demos") / domain, variant=variant, goal=goal,
                           simulator=simulator, cameras=names, stride=stride, overwrite=overwrite,
                           echo=lambda line: typer.echo(line, err=True))
    typer.echo(json.dumps(summary))
    if summary["failed"]:
        raise typer.Exit(1)
