"""How fast a CollisionWorld checks Panda configurations, and how fast the ``ompl`` transit
planner plans around a box of points.

The scene: the Panda at W's origin on a table at ``z = 0``; a box of points (0.24 x 0.24 x
0.5 m, its surface sampled every 2 cm) standing in front of it at ``x = 0.5`` m; the transit
swings joint 1 from -1.2 to +1.2 rad with the hand low and forward (joints 2-7 at
``(0.4, 0, -1.9, 0, 2.3, 0.785)``), so the straight joint-linear path runs through the box.

Figures: ``in_collision`` per configuration for one configuration a call (as RRT-Connect's
state checks) and for batches of 256 (as a motion check or a batched planner), in the box world
and in an empty one (table only); a motion check of the straight path (``segments_free``); the
``ompl`` plan time (default config) over ``--seeds`` seeds, with the path's rows, length and
duration; and, for comparison, the batched fake planner on the same request.

Prints readable lines, then as its last line one JSON object.

    .venv/bin/python benchmarks/transit_speed.py [--seeds 5] [--repeats 200]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.testing.fakes.transit import FAKE_TRANSIT_PLANNER
from caster_core.transit import TransitRequest
from caster_ompl.specs import OMPL


def box_points(centre: np.ndarray, size: np.ndarray, spacing: float = 0.02) -> np.ndarray:
    """Points on the surface of an axis-aligned box, about ``spacing`` apart."""
    axes = [np.linspace(-s / 2, s / 2, max(2, int(round(s / spacing)) + 1)) for s in size]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.any(np.isclose(np.abs(grid), size / 2), axis=1)
    return grid[on_face] + centre


def scene() -> tuple[CollisionWorld, CollisionWorld, np.ndarray, np.ndarray]:
    posture = np.array([0.0, 0.4, 0.0, -1.9, 0.0, 2.3, 0.785])
    q_from, q_to = posture.copy(), posture.copy()
    q_from[0], q_to[0] = -1.2, 1.2
    points = box_points(np.array([0.5, 0.0, 0.25]), np.array([0.24, 0.24, 0.5]))
    box = CollisionWorld("panda", np.eye(4), points, table_z=0.0)
    empty = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), table_z=0.0)
    return box, empty, q_from, q_to


def machine() -> str:
    try:
        text = open("/proc/cpuinfo", encoding="utf-8").read()  # noqa: SIM115 - read once
        name = next(line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name"))
    except (OSError, StopIteration):
        name = platform.processor() or platform.machine()
    return f"{name}, {os.cpu_count()} cores"


def per_config_us(world: CollisionWorld, q: np.ndarray, batch: int, repeats: int) -> float:
    rows = [q[i:i + batch] for i in range(0, len(q) - batch + 1, batch)]
    world.in_collision(rows[0])
    start = time.perf_counter()
    calls = 0
    while calls < repeats:
        for chunk in rows:
            world.in_collision(chunk)
            calls += 1
    return (time.perf_counter() - start) / (calls * batch) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="ompl plans (seeds 0..N-1); the median time is reported")
    parser.add_argument("--repeats", type=int, default=200, help="in_collision calls per timing")
    args = parser.parse_args()

    build = time.perf_counter()
    spheres = robot_spheres("panda")
    spheres_s = time.perf_counter() - build
    box, empty, q_from, q_to = scene()
    kinematics = spheres.kinematics
    q = kinematics.random_configurations(2048, 0)
    straight = np.stack([q_from, q_to])
    assert not box.in_collision(straight).any() and not box.path_free(straight), "the scene's straight path should hit the box"

    figures: dict[str, object] = {
        "machine": machine(),
        "spheres": spheres.count,
        "points": len(box.points_W),
        "robot_spheres_build_s": round(spheres_s, 3),
        "colliding_fraction_random_q": round(float(box.in_collision(q).mean()), 3),
    }
    for name, world in (("box", box), ("empty", empty)):
        figures[f"in_collision_us_per_q_single_{name}"] = round(per_config_us(world, q, 1, args.repeats), 1)
        figures[f"in_collision_us_per_q_batch256_{name}"] = round(per_config_us(world, q, 256, max(8, args.repeats // 50)), 1)
    start = time.perf_counter()
    for _ in range(20):
        box.segments_free(straight[:1], straight[1:])
    figures["motion_check_straight_ms"] = round((time.perf_counter() - start) / 20 * 1e3, 2)
    figures["motion_check_straight_states"] = int(np.ceil(2.4 / 0.05)) + 1

    request = TransitRequest(q_from, q_to, box)
    planner = OMPL.create()
    times, rows, durations, lengths, found = [], [], [], [], 0
    for seed in range(args.seeds):
        start = time.perf_counter()
        (path,) = planner.plan([request], seed)
        times.append(time.perf_counter() - start)
        if path is not None:
            found += 1
            assert box.path_free(path.q)
            rows.append(len(path.q))
            durations.append(path.duration_s)
            lengths.append(float(np.sum(np.linalg.norm(np.diff(path.q, axis=0), axis=1))))
        print(f"ompl seed {seed}: {times[-1]:.3f} s, " + ("no path" if path is None else f"{len(path.q)} rows, {path.duration_s:.2f} s long"))
    figures.update({
        "ompl_plan_s_median": round(statistics.median(times), 3),
        "ompl_plan_s_max": round(max(times), 3),
        "ompl_found": f"{found}/{args.seeds}",
        "ompl_rows_median": statistics.median(rows) if rows else None,
        "ompl_path_rad_median": round(statistics.median(lengths), 2) if lengths else None,
        "ompl_duration_s_median": round(statistics.median(durations), 2) if durations else None,
        "straight_path_rad": round(float(np.linalg.norm(q_to - q_from)), 2),
    })
    fake = FAKE_TRANSIT_PLANNER.create()
    start = time.perf_counter()
    answers = fake.plan([request] * 8, 0)
    figures["fake_batched_8_requests_s"] = round(time.perf_counter() - start, 3)
    figures["fake_found"] = f"{sum(a is not None for a in answers)}/8"

    for key, value in figures.items():
        print(f"{key}: {value}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
