"""``caster policy``: learn closed-loop policies from demonstrations and count trials with them.

``caster policy train DEMOS --out DIR`` fits a Policy plugin (default ``dp3_policy``, DP3-LONG)
on every demonstration under ``DEMOS`` (:func:`caster_core.policy_training.train_policy`).

``caster policy bench DIR --variants sc,gc,lh --seeds 5000-5009 --out OUT`` runs the policy
closed loop in the twin on every (variant, seed) layout's trial goal
(:func:`caster_core.policy_training.policy_trial`) into ``OUT/VARIANT/seed_SEED/`` and counts
them into ``OUT/summary.json`` and ``OUT/table.md`` as ``caster stack bench`` does
(:func:`caster_core.stack.run_bench`); ``--resume`` keeps the trials already written.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds, parse_settings
from caster_core.errors import BadInputError
from caster_core.plugin import Kind

app = typer.Typer(help="Learn closed-loop policies from demonstrations and count trials.", no_args_is_help=True)


@app.command("train")
def train(
    ctx: typer.Context,
    demos: Path = typer.Argument(..., help="A demonstration folder, or a folder with demonstrations below it.", show_default=False),
    out: Path = typer.Option(..., "--out", help="Folder for the learned policy.", show_default=False),
    policy: str = typer.Option("dp3_policy", "--policy", help="Policy plugin."),
    settings: list[str] = typer.Option([], "--set", help="KEY=VALUE for the policy's config (repeatable)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the clouds' subsamples and the training."),
) -> None:
    """Learn a closed-loop policy from demonstrations."""
    from caster_core.policy_training import train_policy

    record = train_policy(state(ctx).registry, demos, out, policy=policy, settings=parse_settings(settings), seed=seed,
                          echo=lambda line: typer.echo(line, err=True))
    typer.echo(json.dumps({"out": str(out), "policy": policy, "demos": len(record["demos"]), "policies": record.get("policies"),
                           "timings": record["timings"]}))


@app.command("bench")
def bench(
    ctx: typer.Context,
    policy_dir: Path = typer.Argument(..., help="A folder written by `caster policy train`.", show_default=False),
    domain: str = typer.Option("mug_tree", "--domain", help="The Domain whose layouts to run."),
    variants: str = typer.Option("sc,gc,lh", "--variants", help="Layout families, comma-separated."),
    seeds: str = typer.Option("5000-5009", "--seeds", help="Trial layouts' seeds (no demonstration of the policy may use them)."),
    out: Path = typer.Option(..., "--out", help="Folder for the trials, summary.json and table.md.", show_default=False),
    method: str = typer.Option(None, "--method", help="Name of this configuration in the table (default: the policy plugin's name)."),
    resume: bool = typer.Option(False, "--resume", help="Keep the trials already in --out and run the rest."),
    videos: int = typer.Option(1, "--videos", min=0, help="Rollout videos for this many trials per variant."),
    control_every: int = typer.Option(8, "--control-every", min=1, help="Frames between control steps (24 fps: 8 asks three times a second)."),
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin (capability closed_loop)."),
    simulator_set: list[str] = typer.Option([], "--simulator-set", help="KEY=VALUE for the simulator's config (repeatable)."),
    policy_set: list[str] = typer.Option([], "--policy-set", help="KEY=VALUE for how the policy runs (threads, device; repeatable)."),
    proposer: str = typer.Option("enumerate", "--proposer", help="SkeletonProposer whose first skeleton a policy made of skills runs."),
    goal: str = typer.Option(None, "--goal", help=(
        "The goal of every trial (default: each layout's trial goal); one mug, 'hang(mug_short, ?)', asks what the demonstrations showed.")),
) -> None:
    """Run a policy closed loop per variant and seed; count successes and partial success."""
    from caster_core.policy_training import POLICY_FILE, first_skeleton, load_policy, policy_trial
    from caster_core.stack import run_bench

    path = policy_dir / POLICY_FILE
    if not path.is_file():
        raise BadInputError(f"{policy_dir}: no {POLICY_FILE}", "train a policy first: caster policy train DEMOS --out FOLDER")
    record = json.loads(path.read_text())
    seed_list = parse_seeds(seeds)
    if domain in record.get("domains", []):
        used = sorted(set(seed_list) & set(record.get("demo_seeds", [])))
        if used:
            raise BadInputError(f"--seeds: the policy was trained on {domain} demonstrations of seeds {used}",
                                "trial layouts must be seeds no demonstration used, e.g. 5000-5009")
    name = record["plugin"]["name"]
    config = {"policy": str(policy_dir), "domain": domain, "variants": [v.strip() for v in variants.split(",") if v.strip()],
              "seeds": seed_list, "method": method or name, "control_every_frames": control_every,
              "plugins": {"policy": name, "simulator": simulator, "proposer": proposer},
              "settings": {"policy": {**record["plugin"]["config"], **parse_settings(policy_set)}, "simulator": parse_settings(simulator_set)},
              **({"goal": goal} if goal else {})}

    def kit() -> Any:
        registry = state(ctx).registry
        the_domain = registry.create(Kind.DOMAIN, domain)
        for v in config["variants"]:
            if v not in the_domain.variants():
                raise BadInputError(f"--variants: {domain} has no variant '{v}'", f"its variants: {', '.join(the_domain.variants())}")
        _, the_policy = load_policy(registry, policy_dir, parse_settings(policy_set))
        twin = registry.create(Kind.SIMULATOR, simulator, config["settings"]["simulator"])
        trial_goal = getattr(the_domain, "trial_goal", None)
        learned = getattr(the_policy, "skills", None)  # a policy made of skills runs the proposer's first skeleton

        def trial(seed: int, variant: str, folder: Path, video: bool) -> dict[str, Any]:
            aim = goal or (trial_goal(seed, variant) if callable(trial_goal) else the_domain.demonstration_goal(seed, variant))
            task = the_domain.task(seed, variant, aim)
            skills = first_skeleton(registry, learned(), task, aim, proposer) if callable(learned) else ()
            return policy_trial(task, aim, twin=twin, policy=the_policy, seed=seed, out=folder, video=video,
                                control_every_frames=control_every, skills=skills)

        return trial

    summary = run_bench(config, kit, out, resume=resume, videos=videos, echo=lambda line: typer.echo(line, err=True))
    typer.echo(json.dumps({v: {k: s[k] for k in ("successes", "trials", "interval95", "partial")} for v, s in summary["variants"].items()}))
