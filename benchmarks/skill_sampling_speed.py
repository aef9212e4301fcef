"""How fast the ``dp3_diffusion`` skill sampler samples, and how long a skill takes to train, with
its default (CPU) configuration.

One fixture skill (``reach[cube,plate]`` of ``caster_core.testing.skill_fixtures``: six
examples, 32 action rows, 1000 points each) is fitted briefly (``--fit-iterations``, default
100: sampling time does not depend on how well the model learned), then ``sample`` draws
``--samples`` trajectories (default 32) for one training example's query: one warm-up call,
then the median of ``--repeats`` timed calls (each with its own seed). Torch uses
``--threads`` CPU threads (default 2).

Training time per skill: the brief fit's time per step times the default ``iterations``
(``estimated``), or, with ``--full-training``, a second fit of the default ``iterations``,
timed (``measured``).

Prints readable lines, then as its last line one JSON object.

    .venv/bin/python benchmarks/skill_sampling_speed.py [--samples 32] [--repeats 5] [--threads 2] [--ddim-steps N] [--full-training]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import torch

from caster_core.skills import SkillQuery
from caster_core.testing.skill_fixtures import REACH_KEY, skill_examples
from caster_dp3.config import DP3Config
from caster_dp3.specs import DP3_SKILL_SAMPLER

TARGET_S = 2.0
"""The sampling time this configuration is chosen to stay under on a 2-core CPU."""


def fit_seconds(config: dict, examples: tuple, folder: Path) -> tuple[object, float]:
    sampler = DP3_SKILL_SAMPLER.create(config)
    start = time.perf_counter()
    sampler.fit(examples, 0, folder)
    return sampler, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=32, help="trajectories per sample call")
    parser.add_argument("--repeats", type=int, default=5, help="timed sample calls (the median is reported)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--fit-iterations", type=int, default=100, help="steps of the brief fit before sampling")
    parser.add_argument("--ddim-steps", type=int, default=None, help="DDIM steps when sampling (default: the config's)")
    parser.add_argument("--full-training", action="store_true", help="also time a fit of the default iterations")
    args = parser.parse_args()

    defaults = DP3Config() if args.ddim_steps is None else DP3Config(ddim_steps=args.ddim_steps)
    examples = tuple(e for e in skill_examples(per_skill=6, horizon=32, num_points=1000, seed=0) if e.skill == REACH_KEY)
    config = {"device": "cpu", "num_threads": args.threads, "ddim_steps": defaults.ddim_steps}
    with tempfile.TemporaryDirectory(prefix="dp3-bench-") as tmp:
        sampler, brief_s = fit_seconds({**config, "iterations": args.fit_iterations, "warmup_iterations": 10}, examples, Path(tmp) / "brief")
        per_step_s = brief_s / args.fit_iterations
        print(f"brief fit: {args.fit_iterations} steps in {brief_s:.1f} s ({1e3 * per_step_s:.0f} ms per step, batch {defaults.batch_size})")
        query = SkillQuery.of(examples[0])
        sampler.sample(query, args.samples, 0)  # warm-up
        times = []
        for seed in range(1, args.repeats + 1):
            start = time.perf_counter()
            out = sampler.sample(query, args.samples, seed)
            times.append(time.perf_counter() - start)
        median_s = statistics.median(times)
        print(f"sample {args.samples} x {out.shape[1]} x {out.shape[2]} ({defaults.ddim_steps} DDIM steps, {defaults.num_points} points): "
              f"median {median_s:.3f} s over {args.repeats} calls (min {min(times):.3f}, max {max(times):.3f}); target < {TARGET_S} s")
        training = {"iterations": defaults.iterations, "estimated_s": round(per_step_s * defaults.iterations, 1)}
        print(f"training one skill, {defaults.iterations} steps: about {training['estimated_s']:.0f} s (from the brief fit)")
        if args.full_training:
            _, full_s = fit_seconds(config, examples, Path(tmp) / "full")
            training["measured_s"] = round(full_s, 1)
            print(f"training one skill, {defaults.iterations} steps: {full_s:.0f} s measured")
    print(json.dumps({
        "benchmark": "skill_sampling_speed",
        "plugin": "dp3_diffusion",
        "samples": args.samples,
        "horizon": int(out.shape[1]),
        "sample_median_s": round(median_s, 4),
        "sample_times_s": [round(t, 4) for t in times],
        "target_s": TARGET_S,
        "under_target": median_s < TARGET_S,
        "training_per_skill": training,
        "config": {k: getattr(defaults, k) for k in ("num_points", "encoder_dim", "channels", "ddim_steps", "batch_size", "iterations", "prediction")},
        "threads": args.threads,
        "torch": torch.__version__,
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
    }))


if __name__ == "__main__":
    main()
