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
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from caster_core.cli.main import state
from caster_core.cli.videos import parse_seeds, parse_settings
from caster_core.errors import BadInputError
from caster_core.plugin import Kind

app = typer.Typer(help="Plan goals with learned skills and count trials.", no_args_is_help=True)

BENCH_FILE = "bench.json"


def _trial_goal(domain: Any, seed: int, variant: str) -> str:
    trial = getattr(domain, "trial_goal", None)
    return trial(seed, variant) if callable(trial) else domain.demonstration_goal(seed, variant)


class _Kit:
    """The plugins a trial needs, built once."""

    def __init__(self, ctx: typer.Context, skills: Path, domain: str, planner: str, proposer: str, transit: str,
                 simulator: str, segmenter: str | None, settings: dict[str, dict[str, Any]]) -> None:
        from caster_core.cli.skills import load_skills

        registry = state(ctx).registry
        self.record, self.sampler, self.effects = load_skills(registry, skills)
        self.domain = registry.create(Kind.DOMAIN, domain)
        self.planner = registry.create(Kind.PLANNER, planner, settings["planner"])
        self.proposer = registry.create(Kind.SKELETON_PROPOSER, proposer, settings["proposer"])
        self.transit = registry.create(Kind.TRANSIT_PLANNER, transit, settings["transit"])
        self.twin = registry.create(Kind.SIMULATOR, simulator)
        self.segmenter = registry.create(Kind.SEGMENTER, segmenter or self.record["plugins"]["segmenter"])

    def trial(self, seed: int, variant: str, goal: str | None, out: Path, video: bool) -> dict[str, Any]:
        from caster_core.stack import run_trial

        goal = goal or _trial_goal(self.domain, seed, variant)
        task = self.domain.task(seed, variant, goal)
        return run_trial(task, goal, twin=self.twin, segmenter=self.segmenter, record=self.record, sampler=self.sampler,
                         effects=self.effects, planner=self.planner, proposer=self.proposer, transit=self.transit,
                         seed=seed, out=out, video=video, symbols=getattr(self.domain, "symbols", None))


def _settings(planner_set: list[str], proposer_set: list[str], transit_set: list[str]) -> dict[str, dict[str, Any]]:
    return {"planner": parse_settings(planner_set), "proposer": parse_settings(proposer_set), "transit": parse_settings(transit_set)}


_PLANNER = typer.Option("stack_dfs", "--planner", help="Planner plugin.")
_PROPOSER = typer.Option("enumerate", "--proposer", help="SkeletonProposer plugin.")
_TRANSIT = typer.Option("ompl", "--transit", help="TransitPlanner plugin.")
_PLANNER_SET = typer.Option([], "--planner-set", help="Planner setting key=value (repeatable).")
_PROPOSER_SET = typer.Option([], "--proposer-set", help="Proposer setting key=value (repeatable).")
_TRANSIT_SET = typer.Option([], "--transit-set", help="Transit planner setting key=value (repeatable).")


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
) -> None:
    """Plan one layout's goal with learned skills; judge the plan in the twin."""
    kit = _Kit(ctx, skills, domain, planner, proposer, transit, simulator, segmenter, _settings(planner_set, proposer_set, transit_set))
    variant = variant or kit.domain.variants()[0]
    result = kit.trial(seed, variant, goal, out, video=True)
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
) -> None:
    """Run trials per variant and seed; count successes (95 % intervals) and partial success."""
    from caster_core.stack import RESULT_FILE

    settings = _settings(planner_set, proposer_set, transit_set)
    variant_list = [v.strip() for v in variants.split(",") if v.strip()]
    seed_list = parse_seeds(seeds)
    config = {"skills": str(skills), "domain": domain, "variants": variant_list, "seeds": seed_list, "method": method,
              "plugins": {"planner": planner, "proposer": proposer, "transit": transit, "simulator": simulator, "segmenter": segmenter},
              "settings": settings}
    bench_file = out / BENCH_FILE
    if bench_file.is_file():
        if not resume:
            raise BadInputError(f"{out} already holds a bench", "pass --resume to continue it, or choose another --out")
        before = json.loads(bench_file.read_text())
        if before != config:
            changed = sorted(k for k in config if before.get(k) != config[k])
            raise BadInputError(f"--resume: {out} was run with other {', '.join(changed)}", "resume with the same options, or choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise BadInputError(f"{out} is not empty and holds no bench", "choose an empty or new --out")
    kit = _Kit(ctx, skills, domain, planner, proposer, transit, simulator, segmenter, settings)
    for v in variant_list:
        if v not in kit.domain.variants():
            raise BadInputError(f"--variants: {domain} has no variant '{v}'", f"its variants: {', '.join(kit.domain.variants())}")
    out.mkdir(parents=True, exist_ok=True)
    bench_file.write_text(json.dumps(config, indent=1))
    results: dict[str, list[dict[str, Any]]] = {}
    total, done = len(variant_list) * len(seed_list), 0
    started = time.perf_counter()
    for v in variant_list:
        for k, seed in enumerate(seed_list):
            done += 1
            folder = out / v / f"seed_{seed:04d}"
            if (folder / RESULT_FILE).is_file():
                result = json.loads((folder / RESULT_FILE).read_text())
                typer.echo(f"[{done}/{total}] {v} seed {seed}: kept", err=True)
            else:
                result = kit.trial(seed, v, None, folder, video=k < videos)
                typer.echo(f"[{done}/{total}] {v} seed {seed}: {'success' if result['success'] else 'failure'}"
                           f" (partial {result['partial']:.2f}, planned in {result['plan_s']:.0f} s): {result['reason'][:160]}", err=True)
            results.setdefault(v, []).append(result)
    summary = _summary(config, results, round(time.perf_counter() - started, 1))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "table.md").write_text(_table(summary))
    typer.echo(json.dumps({v: {k: s[k] for k in ("successes", "trials", "interval95", "partial")} for v, s in summary["variants"].items()}))


def _summary(config: dict[str, Any], results: dict[str, list[dict[str, Any]]], wall_s: float) -> dict[str, Any]:
    from caster_core.stack import wilson_interval

    variants = {}
    for v, rows in results.items():
        wins = sum(bool(r["success"]) for r in rows)
        failures: dict[str, int] = {}
        for r in rows:
            if r["success"]:
                continue
            if not r["found"]:
                key = "no plan"
            else:
                missed = [p.get("atom", p["part"]) for p in r.get("parts", []) if not p["holds"]]
                key = "execution: " + (", ".join(missed) if missed else r["reason"].split(";")[0][:80])
            failures[key] = failures.get(key, 0) + 1
        variants[v] = {"successes": wins, "trials": len(rows), "interval95": [round(x, 3) for x in wilson_interval(wins, len(rows))],
                       "partial": round(float(np.mean([r["partial"] for r in rows])), 3),
                       "plan_s_mean": round(float(np.mean([r["plan_s"] for r in rows])), 1),
                       "plan_s_max": round(float(np.max([r["plan_s"] for r in rows])), 1),
                       "backtracked": sum(bool(r.get("backtracked")) for r in rows), "failures": failures,
                       "seeds": [r["seed"] for r in rows]}
    return {"method": config["method"], "plugins": config["plugins"], "settings": config["settings"], "variants": variants, "wall_s": wall_s}


def _table(summary: dict[str, Any]) -> str:
    variants = summary["variants"]
    head = "| method | " + " | ".join(variants) + " |\n|---|" + "---|" * len(variants) + "\n"
    counts = "| " + summary["method"] + " | " + " | ".join(
        f"{s['successes']} / {s['trials']} ({s['interval95'][0]:.2f}-{s['interval95'][1]:.2f}), partial {s['partial']:.2f}"
        for s in variants.values()) + " |\n"
    lines = [head + counts, "", "Failures:"]
    for v, s in variants.items():
        for why, n in sorted(s["failures"].items(), key=lambda item: -item[1]):
            lines.append(f"- {v}: {n} x {why}")
    return "\n".join(lines) + "\n"
