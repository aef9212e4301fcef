"""How much CEM budget the bench needs: cost reached and success versus population x iterations.

The bench's budget (``stages.optimizer`` of ``pipelines/mimic.yaml`` and ``caster.yaml``) is
chosen once, by this measurement, on video seeds the bench never scores (``--first-seed``,
default 100: seeds 100..119), and committed before the bench runs. Mimic and CASTER are
measured alike: for each budget ``PxI`` the shipped method files are copied with
``stages.optimizer.population = P``, ``iterations = I`` and ``first_video_seed`` into
``OUT/pipelines/<method>_<P>x<I>.yaml``, and one ``caster bench`` over them runs into
``OUT/bench`` (every variant of a task sees the same videos, generated once; ``--resume``
continues an interrupted study).

Per task, method and budget it reports the success rate over ``runs x executions``
evaluation-world executions, the mean best cost of the runs (``best_cost`` in each run's
``optimizer/run_<index>.json``, the feature cost the CEM reached in the twin) and the optimizer
stage's seconds. The last line is one JSON object: per method and budget the mean success over
the tasks, the mean best cost, the candidates per run and the optimizer seconds in all.

    .venv/bin/python benchmarks/cem_budget.py [--tasks banana_in_pan,close_lid]
        [--budgets 16x4,16x8,32x8] [--first-seed 100] [--out runs/budget] [--resume]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("mimic", "caster")


def parse_budgets(text: str) -> list[tuple[int, int]]:
    """``"16x4,32x8"`` -> ``[(16, 4), (32, 8)]`` (population, iterations)."""
    budgets = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        try:
            population, iterations = (int(v) for v in item.lower().split("x"))
        except ValueError:
            raise SystemExit(f"--budgets: {item!r} is not POPULATIONxITERATIONS (for example 16x4)") from None
        if population < 2 or iterations < 1:
            raise SystemExit(f"--budgets: {item!r} needs a population >= 2 and iterations >= 1")
        budgets.append((population, iterations))
    return budgets


def variant(method: str, budget: tuple[int, int]) -> str:
    return f"{method}_{budget[0]}x{budget[1]}"


def method_files(folder: Path, budgets: list[tuple[int, int]], first_seed: int) -> list[str]:
    """The shipped Mimic and CASTER files, one copy per budget, in ``folder``; their names."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for budget in budgets:
        for method in METHODS:
            data = yaml.safe_load((ROOT / "pipelines" / f"{method}.yaml").read_text())
            data["first_video_seed"] = first_seed
            data["stages"]["optimizer"] = {**data["stages"]["optimizer"], "population": budget[0], "iterations": budget[1]}
            name = variant(method, budget)
            (folder / f"{name}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
            names.append(name)
    return names


def cell_figures(run_dir: Path) -> dict[str, Any]:
    """Mean best cost of a run directory's optimizer runs and its optimizer seconds."""
    costs = [json.loads(p.read_text()).get("best_cost") for p in sorted((run_dir / "optimizer").glob("run_[0-9][0-9][0-9].json"))]
    costs = [c for c in costs if c is not None]
    summary = json.loads((run_dir / "summary.json").read_text())
    return {
        "mean_best_cost": sum(costs) / len(costs) if costs else None,
        "optimizer_s": summary["stages"].get("optimizer", {}).get("duration_s"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default="", help="Comma-separated tasks (default: the paper suite).")
    parser.add_argument("--budgets", default="16x4,16x8,32x8", help="Comma-separated POPULATIONxITERATIONS.")
    parser.add_argument("--first-seed", type=int, default=100, help="First video seed (the bench scores 0..19; default 100).")
    parser.add_argument("--out", type=Path, default=Path("runs/budget"), help="Study folder.")
    parser.add_argument("--resume", action="store_true", help="Continue an interrupted study.")
    args = parser.parse_args(argv)

    from caster_core.bench import run_bench
    from caster_core.pipeline.progress import RichProgress
    from caster_core.registry import Registry

    budgets = parse_budgets(args.budgets)
    if args.first_seed < 20:
        raise SystemExit("--first-seed: seeds 0..19 are the bench's; choose the budget on others (default 100)")
    names = method_files(args.out / "pipelines", budgets, args.first_seed)
    tasks = [t for t in args.tasks.split(",") if t]
    result = run_bench(names, tasks, args.out / "bench", resume=args.resume, registry=Registry.discover(),
                       progress=RichProgress(), pipelines_dir=args.out / "pipelines")

    rows = []
    for (task, name), cell in sorted(result.cells.items()):
        method, budget = name.split("_", 1)
        rows.append({"task": task, "method": method, "budget": budget, "success": cell.summary.mean,
                     **cell_figures(cell.run_dir)})
    print(f"{'task':24s} {'method':7s} {'budget':7s} {'success':>8s} {'best cost':>10s} {'optimizer s':>12s}")
    for r in rows:
        cost = "-" if r["mean_best_cost"] is None else f"{r['mean_best_cost']:.4f}"
        print(f"{r['task']:24s} {r['method']:7s} {r['budget']:7s} {r['success']:8.3f} {cost:>10s} {r['optimizer_s'] or 0:12.1f}")
    overall = {}
    for method in METHODS:
        for budget in budgets:
            mine = [r for r in rows if r["method"] == method and r["budget"] == f"{budget[0]}x{budget[1]}"]
            costs = [r["mean_best_cost"] for r in mine if r["mean_best_cost"] is not None]
            overall[variant(method, budget)] = {
                "tasks": len(mine),
                "mean_success": sum(r["success"] for r in mine) / len(mine) if mine else None,
                "mean_best_cost": sum(costs) / len(costs) if costs else None,
                "candidates_per_run": budget[0] * budget[1],
                "optimizer_s": round(sum(r["optimizer_s"] or 0.0 for r in mine), 1),
            }
    print(json.dumps({"first_video_seed": args.first_seed, "budgets": [f"{p}x{i}" for p, i in budgets],
                      "overall": overall, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
