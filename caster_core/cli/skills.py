"""``caster skills``: learn skills from demonstrations, and hang mugs with them.

``caster skills train DEMOS --out SKILLS`` cuts every demonstration under ``DEMOS`` into skills
(a TemporalSegmenter, default ``contact``), segments each skill's entities in every camera
view (a Segmenter, default ``colour_depth``) and fits a SkillSampler and an EffectModel
(default ``dp3_diffusion`` both) on them; what ``SKILLS`` then holds is in
:mod:`caster_core.skill_training`.

``caster skills evaluate SKILLS --domain mug_tree --seeds 1000-1019`` runs the learned skills
open-loop in held-out layouts (:mod:`caster_core.skill_execution`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds, parse_settings
from caster_core.plugin import Kind

app = typer.Typer(help="Learn skills from demonstrations and run them.", no_args_is_help=True)


@app.command("train")
def train(
    ctx: typer.Context,
    demos: Path = typer.Argument(..., help="A demonstration folder, or a folder with demonstrations below it.", show_default=False),
    out: Path = typer.Option(..., "--out", help="Folder for the learned skills.", show_default=False),
    temporal_segmenter: str = typer.Option("contact", "--temporal-segmenter", help="TemporalSegmenter plugin."),
    segmenter: str = typer.Option("colour_depth", "--segmenter", help="Segmenter plugin for the entities' points."),
    sampler: str = typer.Option("dp3_diffusion", "--sampler", help="SkillSampler plugin."),
    effect_model: str = typer.Option("dp3_diffusion", "--effect-model", help="EffectModel plugin."),
    sampler_set: list[str] = typer.Option([], "--sampler-set", help="KEY=VALUE for the sampler's config (repeatable)."),
    effect_set: list[str] = typer.Option([], "--effect-set", help="KEY=VALUE for the effect model's config (repeatable)."),
    horizon: int = typer.Option(32, "--horizon", min=2, help="Action rows per skill example."),
    seed: int = typer.Option(0, "--seed", help="Seed of the point subsample and the training."),
) -> None:
    """Learn a sampler and an effect model per skill from demonstrations."""
    from caster_core.skill_training import train_skills

    record = train_skills(state(ctx).registry, demos, out, temporal_segmenter=temporal_segmenter, segmenter=segmenter, sampler=sampler,
                          effect_model=effect_model, sampler_config=parse_settings(sampler_set), effect_config=parse_settings(effect_set),
                          horizon=horizon, seed=seed, echo=lambda line: typer.echo(line, err=True))
    typer.echo(json.dumps({"out": str(out), "skills": {k: v["examples"] for k, v in record["skills"].items()},
                           "segmentation": record["segmentation"], "effect_labels": record["effect_labels"], "timings": record["timings"]}))


@app.command("evaluate")
def evaluate(
    ctx: typer.Context,
    skills: Path = typer.Argument(..., help="A folder written by `caster skills train`.", show_default=False),
    domain: str = typer.Option("mug_tree", "--domain", help="The Domain whose layouts to run in."),
    seeds: str = typer.Option("1000-1019", "--seeds", help="Held-out layout seeds (none of them a demonstration's)."),
    variant: str = typer.Option(None, "--variant", help="Layout family (default: the domain's first)."),
    out: Path = typer.Option(..., "--out", help="Folder for the results and rollout videos.", show_default=False),
    samples: int = typer.Option(32, "--samples", min=1, help="Trajectories sampled per skill; the first that passes the kinematic check runs."),
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin."),
    segmenter: str = typer.Option(None, "--segmenter", help="Segmenter for the entities' points (default: the one the skills were trained with)."),
    videos: int = typer.Option(2, "--videos", min=0, help="Write the rollout videos of this many layouts."),
) -> None:
    """Run learned skills open loop in held-out layouts; judge them in the twin."""
    from caster_core.skill_execution import run_goal
    from caster_core.skill_training import load_skills

    registry = state(ctx).registry
    record, the_sampler, the_effects = load_skills(registry, skills)
    the_domain = registry.create(Kind.DOMAIN, domain)
    variant = variant or the_domain.variants()[0]
    masker = registry.create(Kind.SEGMENTER, segmenter or record["plugins"]["segmenter"])
    twin = registry.create(Kind.SIMULATOR, simulator)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    start = time.perf_counter()
    seed_list = parse_seeds(seeds)
    for k, seed in enumerate(seed_list, start=1):
        goal = the_domain.demonstration_goal(seed)
        task = the_domain.task(seed, variant, goal)
        result = run_goal(task, goal, twin, masker, the_sampler, the_effects, record, samples=samples, seed=seed,
                          video=out / f"seed_{seed:04d}.mp4" if k <= videos else None)
        results.append({"seed": seed, **result})
        typer.echo(f"[{k}/{len(seed_list)}] seed {seed}: {goal}: {'success' if result['success'] else result['reason']}", err=True)
    success = [r["success"] for r in results]
    errors = [e for r in results for e in r.get("effect_errors", [])]
    summary = {
        "domain": domain, "variant": variant, "seeds": seed_list, "success_rate": float(np.mean(success)),
        "successes": int(np.sum(success)), "layouts": len(success),
        "effect_error_mean_cm": float(np.mean([e["cm"] for e in errors])) if errors else None,
        "effect_error_mean_deg": float(np.mean([e["deg"] for e in errors])) if errors else None,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    (out / "results.json").write_text(json.dumps({"summary": summary, "results": results}, indent=1))
    typer.echo(json.dumps(summary))
