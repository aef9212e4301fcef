"""One video per image-to-video model on a GPU machine with local weights: seconds per video and
peak GPU memory.

Each ``--model NAME=FOLDER`` (a caster-diffusers generator and its local diffusers folder) is
built through the registry, loaded once, and asked for ``--videos`` videos (seeds 0, 1, ...) of
``--frames`` frames at ``--fps`` for one observation image (``--image``, default: a synthetic
textured 640x480 picture) and ``--prompt``. The videos go to ``--out`` as ``NAME/seed_XXX.mp4``
with their provenance (``seed_XXX.json``), so they can be looked at and fed to the ``files``
generator elsewhere. ``--set NAME.FIELD=VALUE`` sets a config field (value as YAML), e.g.
``--set wan22.cpu_offload=model``.

Prints one line per model, then as its last line one JSON object: ``device``, ``torch``,
``diffusers``, and per model ``load_s`` (folder check + weights to the device), ``seconds_per_video``
(mean over the videos, generation and standardization), ``peak_gpu_memory_gib``
(``torch.cuda.max_memory_allocated`` over the model's load and videos; null on a CPU),
``generated`` (frames and size the model made), or ``error`` when it failed (e.g. out of memory).

    .venv/bin/python benchmarks/gpu_smoke.py --model wan22=/models/Wan2.2-I2V-A14B-Diffusers \\
        --model hunyuanvideo15=/models/HunyuanVideo-1.5-Diffusers-480p_i2v_step_distilled --out smoke/
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from caster_core.errors import CasterError
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.testing.fixtures import tiny_observation, tiny_task
from caster_core.types import Observation

DEFAULT_PROMPT = "a person's hand picks up the banana from the table and puts it into the pan, static camera"


def _observation(image: Path | None, width: int, height: int) -> Observation:
    base = tiny_observation(width=width, height=height)
    if image is None:
        return base
    import cv2

    bgr = cv2.imread(str(image), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"error: cannot read image {image}")
    rgb = cv2.cvtColor(cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    return Observation(rgb=rgb, depth=base.depth, intrinsics=base.intrinsics, X_WC=base.X_WC)


def _overrides(items: list[str]) -> dict[str, dict[str, Any]]:
    found: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        name, dot, field = key.partition(".")
        if not sep or not dot:
            raise SystemExit(f"error: --set {item!r} must be NAME.FIELD=VALUE")
        found.setdefault(name, {})[field] = yaml.safe_load(value)
    return found


def smoke(registry: Registry, name: str, config: dict[str, Any], task: TaskSpec, observation: Observation,
          videos: int, frames: int, fps: float, out: Path) -> dict[str, Any]:
    """Build, load and run one generator; timings and peak GPU memory (GiB) of this model alone."""
    import torch

    from caster_core.pipeline.artifacts import save_video

    cuda = torch.cuda.is_available()
    if cuda:
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    result: dict[str, Any] = {"config": config}
    try:
        start = time.perf_counter()
        generator = registry.create(Kind.VIDEO_GENERATOR, name, config)
        generator.pipeline  # noqa: B018 - load the weights now, so load time is not counted per video
        result["load_s"] = round(time.perf_counter() - start, 2)
        seconds = []
        (out / name).mkdir(parents=True, exist_ok=True)
        for seed in range(videos):
            start = time.perf_counter()
            video = generator.generate(task, observation, seed, frames, fps)
            if cuda:
                torch.cuda.synchronize()
            seconds.append(time.perf_counter() - start)
            save_video(out / name, f"seed_{seed:03d}", video)
        result["seconds_per_video"] = round(float(np.mean(seconds)), 2)
        result["generated"] = {
            "frames": video.provenance["source_num_frames"], "size": video.provenance["source_size"],
            "fps": video.provenance["source_fps"],
        }
        result["settings"] = video.provenance["settings"]
    except CasterError as exc:
        result["error"] = f"{exc.message} (hint: {exc.hint})"
    except Exception as exc:  # noqa: BLE001 - report and go on with the next model
        result["error"] = f"{type(exc).__name__}: {exc}".split("\n")[0]
    finally:
        result["peak_gpu_memory_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 2) if cuda else None
        generator = None
        gc.collect()
        if cuda:
            torch.cuda.empty_cache()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", action="append", required=True, help="NAME=FOLDER (repeatable), e.g. wan22=/models/wan")
    parser.add_argument("--set", action="append", default=[], help="NAME.FIELD=VALUE config override (repeatable)")
    parser.add_argument("--image", type=Path, default=None, help="Observation image (default: a synthetic texture).")
    parser.add_argument("--prompt", default=DEFAULT_PROMPT)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--frames", type=int, default=121)
    parser.add_argument("--fps", type=float, default=24.0)
    parser.add_argument("--videos", type=int, default=1, help="Videos (seeds 0..N-1) per model.")
    parser.add_argument("--device", default="auto", help="Device for every model (auto, cuda, cuda:N, cpu).")
    parser.add_argument("--out", type=Path, default=Path("gpu_smoke"))
    args = parser.parse_args()

    import diffusers
    import torch

    registry = Registry.discover()
    overrides = _overrides(args.set)
    task = tiny_task().model_copy(update={"prompt": args.prompt})
    observation = _observation(args.image, args.width, args.height)
    results: dict[str, Any] = {}
    for item in args.model:
        name, sep, folder = item.partition("=")
        if not sep:
            raise SystemExit(f"error: --model {item!r} must be NAME=FOLDER")
        config = {"model_path": folder, "device": args.device, **overrides.get(name, {})}
        results[name] = smoke(registry, name, config, task, observation, args.videos, args.frames, args.fps, args.out)
        line = {k: results[name].get(k) for k in ("load_s", "seconds_per_video", "peak_gpu_memory_gib", "error")}
        print(f"{name}: {json.dumps(line)}", flush=True)
    device = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu"
    print(json.dumps({
        "device": device, "torch": torch.__version__, "diffusers": diffusers.__version__,
        "frames": args.frames, "fps": args.fps, "size": [args.width, args.height], "videos_per_model": args.videos,
        "models": results,
    }))


if __name__ == "__main__":
    main()
