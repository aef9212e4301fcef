"""How the bench scales on Ray: 1 versus 2 workers, Ray's own overhead, and a projection.

Three measurements in one run, on this machine:

1. Ray's overhead on a local cluster of ``--workers`` CPUs: starting it (``ray.init``), the
   first item's latency, and the per-item cost of ``--items`` no-op items through the ``ray``
   Executor, against the ``local`` process pool on the same items.
2. ``caster bench --quick`` on ``--tasks`` (the shipped pipelines, the twin on one thread per
   worker: ``stages.simulator.num_threads: 1`` and ``OMP_NUM_THREADS=1``) three times: in this
   process (``local``, the reference), on Ray with 1 worker and on Ray with 2 workers. Parallel
   efficiency = T(1 worker) / (2 x T(2 workers)). Ray's results are checked against the
   reference: every results.json field but times, paths and how a cell ran, and every
   trajectory file byte for byte.
3. A projection of bench time on N machines of W workers each (:func:`project`), from per-task
   minutes: by default those measured in (2), or ``--task-minutes name=min,...`` (for example
   a full bench's per-task sums from docs/bench.md).

Prints readable lines, then as its last line one JSON object of the figures.

    .venv/bin/python benchmarks/executor_scaling.py [--tasks banana_in_pan,block_in_basket]
        [--methods retarget,mimic,caster] [--out /tmp/executor_scaling] [--task-minutes a=1.5,b=3]
    .venv/bin/python benchmarks/executor_scaling.py --task-minutes a=1.5,b=3 --efficiency 1.0   # project only
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy and torch load: one thread per worker

from caster_core.bench import run_bench  # noqa: E402
from caster_core.pipeline.rundir import read_json  # noqa: E402
from caster_core.registry import Registry  # noqa: E402
from caster_core.testing.bench_results import comparable, trajectory_bytes  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def noop(x: int) -> int:
    return x


def overhead(registry: Registry, workers: int, items: int) -> dict[str, float]:
    """Seconds to start a local cluster, for the first item, and per item, against a process pool."""
    import ray

    started = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, configure_logging=False)
    init_s = time.perf_counter() - started
    executor = registry.create("executor", "ray", {"max_workers": workers})  # uses the cluster this process is connected to
    started = time.perf_counter()
    executor.map(noop, [0])
    first_s = time.perf_counter() - started
    executor.map(noop, list(range(items)))  # warm every worker
    started = time.perf_counter()
    assert executor.map(noop, list(range(items))) == list(range(items))
    per_item_s = (time.perf_counter() - started) / items
    started = time.perf_counter()
    ray.shutdown()
    shutdown_s = time.perf_counter() - started
    pool = registry.create("executor", "local", {"max_workers": workers})
    started = time.perf_counter()
    pool.map(noop, list(range(items)))
    pool_s = time.perf_counter() - started
    return {"ray_init_s": round(init_s, 3), "ray_first_item_s": round(first_s, 3), "ray_per_item_ms": round(1e3 * per_item_s, 3),
            "ray_shutdown_s": round(shutdown_s, 3), "local_pool_map_s": round(pool_s, 3), "items": items}


def one_thread_pipelines(folder: Path, methods: list[str]) -> Path:
    """The shipped method files with the twin on one thread (results do not depend on it)."""
    folder.mkdir(parents=True, exist_ok=True)
    for method in methods:
        spec = yaml.safe_load((ROOT / "pipelines" / f"{method}.yaml").read_text())
        spec["stages"]["simulator"]["num_threads"] = 1
        (folder / f"{method}.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return folder


def timed_bench(label: str, registry: Registry, tasks: list[str], methods: list[str], pipelines: Path, out: Path,
                **executor: Any) -> dict[str, Any]:
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    run_bench(methods, tasks, out, quick=True, registry=registry, pipelines_dir=pipelines, **executor)
    wall_s = time.perf_counter() - started
    results = read_json(out / "results.json")
    task_s = {t: round(sum(float(results["results"][t][m]["duration_s"]) for m in methods), 3) for t in tasks}
    print(f"{label}: {wall_s:.1f} s wall; per task (its methods in order): {task_s}", flush=True)
    return {"wall_s": round(wall_s, 3), "task_s": task_s}


def project(task_minutes: dict[str, float], slots: int, start_min: float = 0.1) -> float:
    """Bench minutes on ``slots`` workers in all: the tasks, longest first, each to the worker
    that frees first (tasks are the work items; a task's methods stay in order), plus
    ``start_min`` to start the cluster and the workers."""
    finish = [0.0] * max(1, slots)
    for minutes in sorted(task_minutes.values(), reverse=True):
        heapq.heapreplace(finish, finish[0] + minutes)
    return start_min + max(finish)


def projection(task_minutes: dict[str, float], efficiency: float, workers_per_machine: int,
               machines: tuple[int, ...] = (1, 2, 4, 8, 16)) -> dict[str, Any]:
    """Minutes on N machines of ``workers_per_machine`` workers, each task ``1 / efficiency``
    slower than alone (workers of one machine share its memory bandwidth and caches)."""
    slowed = {t: m / efficiency for t, m in task_minutes.items()}
    total, longest = sum(task_minutes.values()), max(task_minutes.values())
    rows = {str(n): round(project(slowed, n * workers_per_machine), 2) for n in machines}
    return {"serial_min": round(total, 2), "longest_task_min": round(longest, 2),
            "cap_speedup": round(total / longest, 2), "minutes_on_machines": rows}


def parse_minutes(text: str) -> dict[str, float]:
    """``a=1.5,b=3`` -> ``{"a": 1.5, "b": 3.0}``."""
    return {k.strip(): float(v) for k, v in (item.split("=") for item in text.split(","))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="banana_in_pan,block_in_basket")
    parser.add_argument("--methods", default="retarget,mimic,caster")
    parser.add_argument("--out", type=Path, default=Path("/tmp/executor_scaling"))
    parser.add_argument("--items", type=int, default=1000, help="no-op items for the overhead figures")
    parser.add_argument("--task-minutes", default=None, help="name=minutes,... to project instead of the measured tasks")
    parser.add_argument("--efficiency", type=float, default=None,
                        help="with --task-minutes: project only, at this parallel efficiency (1.0 for minutes that were "
                             "measured with the workers sharing the machine already)")
    args = parser.parse_args()
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    if args.task_minutes and args.efficiency is not None:
        proj = projection(parse_minutes(args.task_minutes), args.efficiency, workers_per_machine=2)
        print(f"projection (2 workers per machine, efficiency {args.efficiency:.2f}): {proj}")
        print(json.dumps({"efficiency": args.efficiency, "projection": proj}))
        return
    registry = Registry.discover()

    cost = overhead(registry, 2, args.items)
    print(f"Ray overhead: {cost}", flush=True)
    pipelines = one_thread_pipelines(args.out / "pipelines", methods)
    reference = timed_bench("local, in this process", registry, tasks, methods, pipelines, args.out / "local")
    one = timed_bench("ray, 1 worker", registry, tasks, methods, pipelines, args.out / "ray1", executor="ray", jobs=1)
    two = timed_bench("ray, 2 workers", registry, tasks, methods, pipelines, args.out / "ray2", executor="ray", jobs=2)
    same = {
        label: comparable(read_json(args.out / label / "results.json")) == comparable(read_json(args.out / "local" / "results.json"))
        and trajectory_bytes(args.out / label) == trajectory_bytes(args.out / "local") != {}
        for label in ("ray1", "ray2")
    }
    efficiency = one["wall_s"] / (2 * two["wall_s"])
    print(f"parallel efficiency at 2 workers: {efficiency:.2f}; same results as local: {same}", flush=True)

    if args.task_minutes:
        minutes = parse_minutes(args.task_minutes)
    else:
        minutes = {t: s / 60 for t, s in one["task_s"].items()}
    proj = projection(minutes, min(1.0, efficiency), workers_per_machine=2)
    print(f"projection (2 workers per machine, efficiency {min(1.0, efficiency):.2f}): {proj}", flush=True)
    print(json.dumps({
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "load_1min": round(os.getloadavg()[0], 2), "python": sys.version.split()[0]},
        "tasks": tasks, "methods": methods, "overhead": cost, "local": reference, "ray_1_worker": one, "ray_2_workers": two,
        "parallel_efficiency_2": round(efficiency, 3), "same_as_local": same, "projection": proj,
    }))


if __name__ == "__main__":
    main()
