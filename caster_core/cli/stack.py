"""``caster stack``: plan goals with learned skills (STACK) and count trials.

``caster stack plan SKILLS --domain mug_tree --variant lh --seed 5000 --out DIR`` plans one
layout's trial goal (or ``--goal``) with a Planner (default ``stack_dfs``), a SkeletonProposer
(``enumerate``) and a TransitPlanner (``ompl``), writes the plan, the search tree and its
picture, rolls the plan out in the twin and judges it (:mod:`caster_core.stack`).

``caster stack bench SKILLS --variants sc,gc,lh --seeds 5000-5009 --out DIR`` runs every
(variant, seed) trial into ``DIR/VARIANT/seed_SEED/`` and writes ``DIR/summary.json`` and
``DIR/table.md``: success counts with 95 % intervals, partial success, planning time, and why
the failures failed. ``--resume`` keeps the trials already written and runs the rest.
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

app = typer.Typer(help="Plan goals with learned skills and count trials.", no_args_is_help=True)

def _trial_goal(domain: Any, seed: int, variant: str) -> str:
    trial = getattr(domain, "trial_goal", None)
    return trial(seed, variant) if callable(trial) else domain.demonstration_goal(seed, variant)


class _Kit:
    """The plugins a trial needs, built once."""

    def __init__(self, ctx: typer.Context, skills: Path, domain: str, planner: str, proposer: str, transit: str,
                 simulator: str, segmenter: str | None, settings: dict[str, dict[str, Any]]) -> None:
        from caster_core.skill_training import load_skills

        registry = state(ctx).registry
        self.record, self.sampler, self.effects = load_skills(registry, skills)
        self.domain = registry.create(Kind.DOMAIN, domain)
        self.planner = registry.create(Kind.PLANNER, planner, settings["planner"])
        self.proposer = registry.create(Kind.SKELETON_PROPOSER, proposer, settings["proposer"])
        self.transit = registry.create(Kind.TRANSIT_PLANNER, transit, settings["transit"])
        self.twin = registry.create(Kind.SIMULATOR, simulator)
        self.segmenter = registry.create(Kind.SEGMENTER, segmenter or self.record["plugins"]["segmenter"])

    def trial(self, seed: int, variant: str, goal: str | None, out: Path, video: bool, replan: str = "off") -> dict[str, Any]:
        from caster_core.stack import run_trial

        goal = goal or _trial_goal(self.domain, seed, variant)
        task = self.domain.task(seed, variant, goal)
        return run_trial(task, goal, twin=self.twin, segmenter=self.segmenter, record=self.record, sampler=self.sampler,
                         effects=self.effects, planner=self.planner, proposer=self.proposer, transit=self.transit,
                         seed=seed, out=out, video=video, symbols=getattr(self.domain, "symbols", None), replan=replan)


def _replan_mode(value: str) -> str:
    from caster_core.stack import REPLAN_MODES

    if value not in REPLAN_MODES:
        raise BadInputError(f"--replan {value!r} is not one of {', '.join(REPLAN_MODES)}", "off runs the plan open loop")
    return value


def _settings(planner_set: list[str], proposer_set: list[str], transit_set: list[str]) -> dict[str, dict[str, Any]]:
    return {"planner": parse_settings(planner_set), "proposer": parse_settings(proposer_set), "transit": parse_settings(transit_set)}


_PLANNER = typer.Option("stack_dfs", "--planner", help="Planner plugin.")
_PROPOSER = typer.Option("enumerate", "--proposer", help="SkeletonProposer plugin.")
_TRANSIT = typer.Option("ompl", "--transit", help="TransitPlanner plugin.")
_PLANNER_SET = typer.Option([], "--planner-set", help="Planner setting key=value (repeatable).")
_PROPOSER_SET = typer.Option([], "--proposer-set", help="Proposer setting key=value (repeatable).")
_TRANSIT_SET = typer.Option([], "--transit-set", help="Transit planner setting key=value (repeatable).")
_REPLAN = typer.Option("off", "--replan", help=(
    "off: the whole plan open loop; hand_empty: run it up to the next time the hand is empty, look at the twin again and plan what is left; "
    "skill: the same after every skill, the rest of the plan's skeleton planned again."))


@app.command("plan")
def plan(
    ctx: typer.Context,
    skills: Path = typer.Argument(..., help="A folder written by `caster skills train`.", show_default=False),
    domain: str = typer.Option("mug_tree", "--domain", help="The Domain whose layout to plan in."),
    variant: str = typer.Option(None, "--variant", help="Layout family (default: the domain's first)."),
    seed: int = typer.Option(..., "--seed", min=0, help="The layout's seed.", show_default=False),
    goal: str = typer.Option(None, "--goal", help="The goal (default: the domain's trial goal of the layout)."),
    out: Path = typer.Option(..., "--out", help="Folder for plan.json, tree.png, result.json and rollout.mp4.", show_default=False),
    planner: str = _PLANNER, proposer: str = _PROPOSER, transit: str = _TRANSIT,
    planner_set: list[str] = _PLANNER_SET, proposer_set: list[str] = _PROPOSER_SET, transit_set: list[str] = _TRANSIT_SET,
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin."),
    segmenter: str = typer.Option(None, "--segmenter", help="Segmenter (default: the one the skills were trained with)."),
    replan: str = _REPLAN,
) -> None:
    """Plan one layout's goal with learned skills; judge the plan in the twin."""
    replan = _replan_mode(replan)
    kit = _Kit(ctx, skills, domain, planner, proposer, transit, simulator, segmenter, _settings(planner_set, proposer_set, transit_set))
    variant = variant or kit.domain.variants()[0]
    result = kit.trial(seed, variant, goal, out, video=True, replan=replan)
    typer.echo(f"{'success' if result['success'] else 'failure'}: {result['reason']}", err=True)
    typer.echo(json.dumps({k: result[k] for k in ("goal", "found", "success", "partial", "plan_s", "skeletons_tried", "nodes", "rejected")}))


@app.command("bench")
def bench(
    ctx: typer.Context,
    skills: Path = typer.Argument(..., help="A folder written by `caster skills train`.", show_default=False),
    domain: str = typer.Option("mug_tree", "--domain", help="The Domain whose layouts to run."),
    variants: str = typer.Option("sc,gc,lh", "--variants", help="Layout families, comma-separated."),
    seeds: str = typer.Option("5000-5009", "--seeds", help="Trial layouts' seeds (fixed; no demonstration uses them)."),
    out: Path = typer.Option(..., "--out", help="Folder for the trials, summary.json and table.md.", show_default=False),
    method: str = typer.Option("stack", "--method", help="Name of this configuration in the table."),
    resume: bool = typer.Option(False, "--resume", help="Keep the trials already in --out and run the rest."),
    videos: int = typer.Option(1, "--videos", min=0, help="Rollout videos for this many trials per variant."),
    planner: str = _PLANNER, proposer: str = _PROPOSER, transit: str = _TRANSIT,
    planner_set: list[str] = _PLANNER_SET, proposer_set: list[str] = _PROPOSER_SET, transit_set: list[str] = _TRANSIT_SET,
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin."),
    segmenter: str = typer.Option(None, "--segmenter", help="Segmenter (default: the one the skills were trained with)."),
    replan: str = _REPLAN,
) -> None:
    """Run trials per variant and seed; count successes (95 % intervals) and partial success."""
    from caster_core.stack import run_bench

    settings = _settings(planner_set, proposer_set, transit_set)
    replan = _replan_mode(replan)
    config = {"skills": str(skills), "domain": domain, "variants": [v.strip() for v in variants.split(",") if v.strip()],
              "seeds": parse_seeds(seeds), "method": method,
              "plugins": {"planner": planner, "proposer": proposer, "transit": transit, "simulator": simulator, "segmenter": segmenter},
              "settings": settings, **({"replan": replan} if replan != "off" else {})}

    def kit() -> Any:
        built = _Kit(ctx, skills, domain, planner, proposer, transit, simulator, segmenter, settings)
        for v in config["variants"]:
            if v not in built.domain.variants():
                raise BadInputError(f"--variants: {domain} has no variant '{v}'", f"its variants: {', '.join(built.domain.variants())}")
        return lambda seed, variant, folder, video: built.trial(seed, variant, None, folder, video, replan)

    summary = run_bench(config, kit, out, resume=resume, videos=videos, echo=lambda line: typer.echo(line, err=True))
    typer.echo(json.dumps({v: {k: s[k] for k in ("successes", "trials", "interval95", "partial")} for v, s in summary["variants"].items()}))
