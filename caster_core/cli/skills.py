"""``caster skills``: learn skills from demonstrations, and hang mugs with them.

``caster skills train DEMOS --out SKILLS`` cuts every demonstration under ``DEMOS`` into skills
(a TemporalSegmenter, default ``contact``), segments each skill's entities in every camera
view (a Segmenter, default ``colour_depth``), builds the examples (:mod:`caster_core.skill_data`)
and fits a SkillSampler and an EffectModel (default ``dp3_diffusion`` both) on them. It writes:

- ``SKILLS/sampler.bin`` and ``SKILLS/effects.bin``: the fitted models (their plugins' ``save``);
- ``SKILLS/skills.json``: the plugins and configs, every skill with its example count and mean
  duration, the entity segmentation's scores against the twin's truth (where the demos have
  it), the effect labels' errors, timings;
- ``SKILLS/checkpoints/``: the models' checkpoints (a second run resumes from them).

``caster skills evaluate SKILLS --domain mug_tree --seeds 1000-1019`` runs the learned skills
open-loop in held-out layouts (:mod:`caster_core.skill_execution`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds, parse_settings
from caster_core.errors import BadInputError
from caster_core.plugin import Kind

app = typer.Typer(help="Learn skills from demonstrations and run them.", no_args_is_help=True)

SKILLS_FILE = "skills.json"


def _mask_scores(masks: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """Per entity with truth pixels: (accuracy = recall of its pixels, IoU)."""
    out = []
    for name, mask in masks.items():
        true = truth.get(name)
        if true is None or not true.any():
            continue
        inter = float((mask & true).sum())
        out.append((inter / float(true.sum()), inter / float((mask | true).sum())))
    return out


def _effect_error(example: Any, segment: Any, truth: Any) -> list[tuple[str, float, float]]:
    """Per moving entity the effect label's error against the twin: (name, cm at the object's
    origin, deg)."""
    from caster_core.geometry import matrix_to_quat, pose_to_matrix, quat_angle
    from caster_core.skills import pose_from_9d

    out = []
    X_WA = pose_to_matrix(example.X_WA)
    end = min(segment.end, truth.object_poses.shape[0]) - 1
    for k, name in enumerate(example.entities):
        if name not in truth.object_names:
            continue
        i = truth.object_names.index(name)
        X0, X1 = pose_to_matrix(truth.object_poses[segment.start, i]), pose_to_matrix(truth.object_poses[end, i])
        true_A = np.linalg.inv(X_WA) @ X1 @ np.linalg.inv(X0) @ X_WA
        est_A = pose_to_matrix(pose_from_9d(example.effects[k]))
        origin = np.linalg.inv(X_WA) @ X0[:, 3]
        cm = 100.0 * float(np.linalg.norm((true_A @ origin)[:3] - (est_A @ origin)[:3]))
        out.append((name, cm, float(np.degrees(quat_angle(matrix_to_quat(true_A[:3, :3]), matrix_to_quat(est_A[:3, :3]))))))
    return out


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
    from caster_core.demos import demo_folders, load_demo, load_truth
    from caster_core.skill_data import ExtractionSettings, examples_from_demo
    from caster_core.skill_execution import skill_table

    registry = state(ctx).registry
    folders = demo_folders(demos)
    cutter = registry.create(Kind.TEMPORAL_SEGMENTER, temporal_segmenter)
    masker = registry.create(Kind.SEGMENTER, segmenter)
    sampler_config, effect_config = parse_settings(sampler_set), parse_settings(effect_set)
    the_sampler = registry.create(Kind.SKILL_SAMPLER, sampler, sampler_config)
    the_effects = registry.create(Kind.EFFECT_MODEL, effect_model, effect_config)
    settings = ExtractionSettings(horizon=horizon, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    examples, scores, effect_errors, per_demo = [], [], [], []
    for k, folder in enumerate(folders, start=1):
        demo = load_demo(folder)
        segments = cutter.segment(demo, demo.task.object_descriptions())
        data = examples_from_demo(demo, segments, masker, settings, source=str(folder))
        truth = load_truth(folder) if (folder / "truth.json").is_file() else None
        for item in data:
            examples.append(item.example)
            if truth is not None:
                for camera, position in item.positions.items():
                    scores += _mask_scores(item.masks[camera], truth.masks(camera, position))
                effect_errors += _effect_error(item.example, item.segment, truth)
        per_demo.append({"demo": str(folder), "skills": [item.example.skill for item in data]})
        typer.echo(f"[{k}/{len(folders)}] {folder}: {', '.join(d.example.skill for d in data) or 'no skills'}", err=True)
    if not examples:
        raise BadInputError(f"{demos}: the temporal segmenter found no skills in {len(folders)} demonstrations",
                            "check the demonstrations' gripper signals, or try another --temporal-segmenter")
    extract_s = time.perf_counter() - start

    def progress(report: Any) -> None:
        if int(report.get("iteration", 0)) % 500 == 0 or report.get("iteration") == report.get("iterations"):
            typer.echo(f"  {report.get('skill')}: {report.get('iteration')}/{report.get('iterations')} loss {float(report.get('loss', float('nan'))):.4f}", err=True)

    timings = {"extract_s": round(extract_s, 1)}
    for name, model, file in (("sampler", the_sampler, "sampler.bin"), ("effects", the_effects, "effects.bin")):
        t0 = time.perf_counter()
        typer.echo(f"fitting the {name} on {len(examples)} examples", err=True)
        model.fit(examples, seed, out / "checkpoints" / name, progress)
        model.save(out / file)
        timings[f"{name}_fit_s"] = round(time.perf_counter() - t0, 1)
    skills = skill_table(examples)
    record = {
        "format": 1, "demos": [str(f) for f in folders], "horizon": horizon, "seed": seed,
        "plugins": {"temporal_segmenter": temporal_segmenter, "segmenter": segmenter,
                    "sampler": {"name": sampler, "config": sampler_config},
                    "effect_model": {"name": effect_model, "config": effect_config}},
        "skills": skills, "per_demo": per_demo, "timings": timings,
        "segmentation": ({"masks": len(scores), "mAcc": float(np.mean([a for a, _ in scores])),
                          "mIoU": float(np.mean([i for _, i in scores]))} if scores else None),
        "effect_labels": ({"entities": len(effect_errors), "mean_cm": float(np.mean([e[1] for e in effect_errors])),
                           "mean_deg": float(np.mean([e[2] for e in effect_errors]))} if effect_errors else None),
    }
    (out / SKILLS_FILE).write_text(json.dumps(record, indent=1))
    typer.echo(json.dumps({"out": str(out), "skills": {k: v["examples"] for k, v in skills.items()},
                           "segmentation": record["segmentation"], "effect_labels": record["effect_labels"], "timings": timings}))


def load_skills(registry: Any, folder: Path) -> tuple[dict[str, Any], Any, Any]:
    """``skills.json`` and the sampler and effect model it names, loaded from ``folder``."""
    path = folder / SKILLS_FILE
    if not path.is_file():
        raise BadInputError(f"{folder}: no {SKILLS_FILE}", "learn skills first: caster skills train DEMOS --out FOLDER")
    record = json.loads(path.read_text())
    plugins = record["plugins"]
    the_sampler = registry.create(Kind.SKILL_SAMPLER, plugins["sampler"]["name"], plugins["sampler"]["config"])
    the_sampler.load(folder / "sampler.bin")
    the_effects = registry.create(Kind.EFFECT_MODEL, plugins["effect_model"]["name"], plugins["effect_model"]["config"])
    the_effects.load(folder / "effects.bin")
    return record, the_sampler, the_effects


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
