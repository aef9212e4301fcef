"""Which of the paper's two mechanisms a finished bench shows, per task, from its run directories.

The paper explains CASTER > Mimic > Retarget by two mechanisms: Retarget carries the video's
infeasible motion into the world (its executions collide: ``irrelevant_force``), and Mimic
matches every waypoint of one video, including those the video gets wrong (its runs find no
feasible candidate, or put the object where that one video did), where CASTER's reference asks
only for what the retained videos agree on. This script reads a ``caster bench`` folder and, per
task and method, reports:

- the executions by the stage they failed at (:mod:`caster_core.failures`) and the runs
  without trajectory, with their reasons;
- the runs split by their video: *gross* when the scripted generator's truth sidecar marks an
  error of the video's story (``wrong_goal``, ``teleport``, ``interpenetration``, ``float``,
  ``still_motion:*``; the continuous path, orientation and timing noise every video has is not
  counted), *clean* otherwise; the success of each group. A method that follows its video
  fails on the gross ones; one that uses what the videos agree on should not.

Prints one markdown table, then as its last line one JSON object.

    .venv/bin/python benchmarks/bench_mechanisms.py --bench runs/bench [--tasks a,b] [--methods retarget,mimic,caster]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

GROSS = ("wrong_goal", "teleport", "interpenetration", "float")
GROSS_PREFIXES = ("still_motion:",)


def gross_errors(truth_json: dict[str, Any]) -> list[str]:
    """The story errors a truth sidecar marks on at least one frame."""
    return sorted(label for label, frames in (truth_json.get("error_frames") or {}).items()
                  if frames and (label in GROSS or label.startswith(GROSS_PREFIXES)))


def cell(run_dir: Path) -> dict[str, Any]:
    """One (task, method) run directory: failures, runs without trajectory, runs by video kind."""
    runs = [json.loads(p.read_text()) for p in sorted((run_dir / "optimizer").glob("run_[0-9][0-9][0-9].json"))]
    failures: Counter[str] = Counter()
    without: list[str] = []
    groups: dict[str, list[float]] = {"gross": [], "clean": []}
    errors_seen: Counter[str] = Counter()
    for run in runs:
        for x in run.get("executions") or []:
            failures[x.get("failure") or "unknown"] += 1
        if run.get("status") != "executed":
            without.append(str(run.get("reason")))
        video = run.get("video_seed")
        truth = run_dir / "video_generator" / f"seed_{video:03d}.truth.json" if video is not None else None
        if truth is None or not truth.is_file():
            continue
        labels = gross_errors(json.loads(truth.read_text()))
        errors_seen.update(labels)
        groups["gross" if labels else "clean"].append(float(run.get("success_rate") or 0.0))
    return {
        "runs": len(runs),
        "success": sum(float(r.get("success_rate") or 0.0) for r in runs) / max(1, len(runs)),
        "failures": dict(sorted(failures.items())),
        "without_trajectory": without,
        "gross_runs": len(groups["gross"]),
        "gross_success": sum(groups["gross"]) / len(groups["gross"]) if groups["gross"] else None,
        "clean_runs": len(groups["clean"]),
        "clean_success": sum(groups["clean"]) / len(groups["clean"]) if groups["clean"] else None,
        "gross_errors": dict(sorted(errors_seen.items())),
    }


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def markdown(table: dict[str, dict[str, dict[str, Any]]]) -> str:
    stages = sorted({k for t in table.values() for c in t.values() for k in c["failures"] if k != "success"})
    lines = ["| task | method | success | " + " | ".join(stages) + " | runs without trajectory | gross-video runs: success | clean-video runs: success |",
             "|" + "---|" * (len(stages) + 6)]
    for task, methods in table.items():
        for method, c in methods.items():
            lines.append(f"| {task} | {method} | {_pct(c['success'])} | " + " | ".join(str(c["failures"].get(s, 0)) for s in stages)
                         + f" | {len(c['without_trajectory'])} | {c['gross_runs']}: {_pct(c['gross_success'])}"
                         + f" | {c['clean_runs']}: {_pct(c['clean_success'])} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bench", type=Path, required=True, help="A finished caster bench folder.")
    parser.add_argument("--tasks", default="", help="Comma-separated tasks (default: those of results.json).")
    parser.add_argument("--methods", default="", help="Comma-separated methods (default: those of results.json).")
    args = parser.parse_args(argv)
    results_path = args.bench / "results.json"
    if not results_path.is_file():
        raise SystemExit(f"--bench: {results_path} is missing; run `caster bench --out {args.bench}` first")
    results = json.loads(results_path.read_text())
    tasks = [t for t in args.tasks.split(",") if t] or results["tasks"]
    methods = [m for m in args.methods.split(",") if m] or results["methods"]
    table = {t: {m: cell(args.bench / t / m) for m in methods} for t in tasks}
    print(markdown(table))
    print(json.dumps({"bench": str(args.bench), "tasks": table}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
