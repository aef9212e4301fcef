"""How much of an optimization run the optimizer itself takes, when each candidate costs 1 ms.

The problem is the contract's 24-D shifted quadratic whose batched cost also sleeps
``per_candidate_ms * B`` for a batch of ``B`` (``time.sleep``: it stands for a simulator in
another process and keeps the CPU free; its overshoot, ~0.1 ms per call on Linux, lands inside
the measured cost time, so it does not inflate the overhead). For each optimizer the script
measures the wall time of ``minimize`` and the time spent inside the cost function;
everything else (sampling, ranking, refitting, building the Evaluation and OptResult) is the
optimizer's overhead. A second run with a free cost gives the optimizer's own time per
iteration.

Prints readable lines, then as its last line one JSON object: ``overhead_fraction`` (the worst of
cem and mppi: optimizer time / total time), per-optimizer figures and the settings.

    .venv/bin/python benchmarks/optimizer_overhead.py [--population 64] [--iterations 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from typing import Any

import numpy as np

from caster_core.problem import FunctionProblem
from caster_core.registry import Registry
from caster_core.testing.problems import shifted_quadratic


class TimedCost:
    """A batched cost ``(B, D) -> (B,)`` that sleeps ``per_candidate_s * B`` and times itself."""

    def __init__(self, inner: Any, per_candidate_s: float) -> None:
        self.inner = inner
        self.per_candidate_s = per_candidate_s
        self.seconds = 0.0
        self.calls = 0
        self.candidates = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        if self.per_candidate_s > 0:
            time.sleep(self.per_candidate_s * x.shape[0])
        out = self.inner(x)
        self.seconds += time.perf_counter() - start
        self.calls += 1
        self.candidates += x.shape[0]
        return out


def measure(optimizer: Any, dimension: int, per_candidate_s: float, seed: int) -> dict[str, float]:
    known = shifted_quadratic(dimension)
    cost = TimedCost(known.problem.cost, per_candidate_s)
    problem = FunctionProblem(known.problem.bounds, cost, name="timed_quadratic")
    start = time.perf_counter()
    result = optimizer.minimize(problem, known.init, seed)
    total = time.perf_counter() - start
    return {
        "total_s": total,
        "cost_s": cost.seconds,
        "optimizer_s": total - cost.seconds,
        "evaluations": cost.candidates,
        "iterations": int(result.history.num_iterations),
        "distance_to_optimum": float(np.linalg.norm(result.best - known.x_star)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--dimension", type=int, default=24)
    parser.add_argument("--per-candidate-ms", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs per optimizer (seeds 0..repeats-1); timings of the median run are reported")
    args = parser.parse_args()

    registry = Registry.discover()
    settings = {"population": args.population, "iterations": args.iterations}
    configs = {"cem": settings, "mppi": settings, "replay": {}}
    figures: dict[str, dict[str, float]] = {}
    for name, config in configs.items():
        optimizer = registry.create("optimizer", name, config)
        measure(optimizer, args.dimension, 0.0, 0)  # warm-up: imports, caches
        runs = [measure(optimizer, args.dimension, args.per_candidate_ms / 1000.0, r) for r in range(args.repeats)]
        median = sorted(runs, key=lambda r: r["total_s"])[len(runs) // 2]
        free = [measure(optimizer, args.dimension, 0.0, r) for r in range(args.repeats)]
        own_s = statistics.median(r["total_s"] for r in free)
        figure = dict(median)
        figure["distance_to_optimum"] = statistics.median(r["distance_to_optimum"] for r in runs)
        figure["overhead_fraction"] = median["optimizer_s"] / median["total_s"]
        figure["optimizer_ms_per_iteration_free_cost"] = 1000.0 * own_s / free[0]["iterations"]
        figures[name] = figure
        print(
            f"{name:7s} total {figure['total_s']:7.3f} s  in cost {figure['cost_s']:7.3f} s  "
            f"optimizer {1000 * figure['optimizer_s']:7.1f} ms  overhead {100 * figure['overhead_fraction']:5.2f} %  "
            f"({int(figure['evaluations'])} evaluations, {int(figure['iterations'])} iterations; "
            f"free-cost run {figure['optimizer_ms_per_iteration_free_cost']:.2f} ms/iteration; "
            f"median distance to optimum {figure['distance_to_optimum']:.3f})"
        )

    worst = max(figures["cem"]["overhead_fraction"], figures["mppi"]["overhead_fraction"])
    print(f"worst overhead of cem/mppi: {100 * worst:.2f} % of wall time (target < 5 %)")
    report = {
        "overhead_fraction": worst,
        "optimizers": {name: {k: round(v, 6) for k, v in fig.items()} for name, fig in figures.items()},
        "settings": {
            "population": args.population,
            "iterations": args.iterations,
            "dimension": args.dimension,
            "per_candidate_ms": args.per_candidate_ms,
            "repeats": args.repeats,
            "cost_delay": "time.sleep",
        },
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__},
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
