"""``caster videos``: make videos with a VideoGenerator and look at them.

``caster videos generate TASK --generator NAME --seeds 0-19 --out DIR`` renders the task's
observation with a simulator (the scene's first camera), asks the generator for one video per
seed and writes, per seed, ``seed_XXX.mp4`` (+ ``seed_XXX.json`` with fps and provenance,
``seed_XXX.depth.npz`` when the video has depth (:mod:`caster_core.depthfile`),
``seed_XXX.truth.npz``/``.truth.json`` when the generator declares ``ground_truth``), then
``contact_sheet.png``, and prints one JSON line.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer
import yaml
from numpy.typing import NDArray

from caster_core.cli.main import state
from caster_core.errors import BadInputError
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.types import Observation

app = typer.Typer(help="Generate videos of a task and look at them.", no_args_is_help=True)

SHEET_ROWS = 8
SHEET_COLUMNS = 6
TILE_WIDTH = 200


def keep_freed_memory(limit_bytes: int = 1 << 30) -> bool:
    """Ask glibc's allocator to keep freed blocks up to ``limit_bytes`` in the process (raise
    its mmap and trim thresholds), so the next video's frame arrays (~110 MB at 640x480 x 121)
    reuse memory instead of faulting fresh pages in; on the measured machines a fresh 110 MB
    array costs ~0.5 s of page faults, a reused one ~0.03 s. Returns False where it does not
    apply (not glibc)."""
    import ctypes
    import ctypes.util
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    return bool(mallopt(M_MMAP_THRESHOLD, limit_bytes // 2) and mallopt(M_TRIM_THRESHOLD, limit_bytes))


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-19"``, ``"3"`` or ``"0,2,5-7"`` (sorted, unique, >= 0)."""
    seeds: set[int] = set()
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            if "-" in part:
                low, high = (int(v) for v in part.split("-", 1))
                if low > high:
                    raise ValueError(part)
                seeds.update(range(low, high + 1))
            else:
                seeds.add(int(part))
    except ValueError:
        raise BadInputError(f"--seeds {text!r} is not a list of seeds", "write e.g. 0-19, 3 or 0,2,5-7") from None
    if not seeds or min(seeds) < 0:
        raise BadInputError(f"--seeds {text!r} gives no seeds >= 0", "write e.g. 0-19")
    return sorted(seeds)


def parse_settings(items: list[str]) -> dict[str, Any]:
    """``key=value`` items (values parsed as YAML) as a config mapping."""
    config: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise BadInputError(f"--set {item!r} is not key=value", "write e.g. --set profile=poor")
        config[key.strip()] = yaml.safe_load(value)
    return config


def sheet_row(seed: int, frames: NDArray[np.uint8], fps: float, columns: int = SHEET_COLUMNS) -> NDArray[np.uint8]:
    """One contact-sheet row (RGB): ``columns`` evenly spaced frames of ``frames`` ``(T, H, W,
    3)``, each ``TILE_WIDTH`` px wide and labelled with the seed and the frame's time."""
    import cv2

    T, H, W, _ = frames.shape
    width = TILE_WIDTH
    height = max(1, int(round(H * width / W)))
    tiles = []
    for index in np.linspace(0, T - 1, min(columns, T)).round().astype(int):
        tile = cv2.resize(frames[index], (width, height), interpolation=cv2.INTER_AREA)
        cv2.rectangle(tile, (0, 0), (width, 16), (0, 0, 0), -1)
        cv2.putText(tile, f"seed {seed}  t={index / fps:.2f}s", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(np.pad(tile, ((1, 1), (1, 1), (0, 0)), constant_values=255))
    while len(tiles) < columns:
        tiles.append(np.full_like(tiles[0], 255))
    return np.concatenate(tiles, axis=1)


def check_decodes(path: Path, shape: tuple[int, ...]) -> None:
    """Raise unless OpenCV opens ``path``, reports ``shape[0]`` frames and decodes its first
    frame at ``(H, W)`` = ``shape[1:3]`` (a full decode costs ~0.2 s per 640x480 video)."""
    import cv2

    capture = cv2.VideoCapture(str(path))
    try:
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else -1
        ok, frame = capture.read() if capture.isOpened() else (False, None)
    finally:
        capture.release()
    if not ok or count != shape[0] or frame.shape[:2] != tuple(shape[1:3]):
        got = "nothing" if not ok else f"{count} frames of {frame.shape[1]}x{frame.shape[0]}"
        raise BadInputError(f"{path} does not decode as written: OpenCV reads {got}, expected {shape[0]} frames of {shape[2]}x{shape[1]}")


def _generate_seeds(
    registry: Registry, generator: str, config: dict[str, Any], task: TaskSpec, observation: Observation,
    seeds: list[int], out: Path, frames: int, fps: float, sheet_seeds: set[int],
) -> dict[int, NDArray[np.uint8]]:
    """Generate and write the videos of ``seeds``; returns the contact-sheet rows of ``sheet_seeds``."""
    from caster_core.pipeline.artifacts import save_video
    from caster_core.truthfile import save_truth
    from caster_core.types import Video

    spec = registry.get(Kind.VIDEO_GENERATOR, generator)
    model = spec.create(config)
    with_truth = "ground_truth" in spec.capabilities
    rows: dict[int, NDArray[np.uint8]] = {}
    for seed in seeds:
        stem = f"seed_{seed:03d}"
        if with_truth:
            video, truth = model.generate_with_truth(task, observation, seed, frames, fps)
            save_truth(out, stem, truth)
        else:
            video = model.generate(task, observation, seed, frames, fps)
        if not isinstance(video, Video):
            raise BadInputError(f"generator '{generator}' returned a {type(video).__name__}, not a Video")
        save_video(out, stem, video)
        check_decodes(out / f"{stem}.mp4", video.frames.shape)
        if seed in sheet_seeds:
            rows[seed] = sheet_row(seed, video.frames, video.fps)
    return rows


def _worker(job: tuple[str, dict[str, Any], list[int], str, int, float, list[int]]) -> dict[int, NDArray[np.uint8]]:
    """A process-pool job: the observation and task are read from the output folder; plugins
    are discovered from the environment."""
    from caster_core.pipeline.artifacts import load_observation
    from caster_core.tasks import load_task_file

    generator, config, seeds, out, frames, fps, sheet_seeds = job
    keep_freed_memory()
    folder = Path(out)
    task = load_task_file(folder / "task.yaml")
    observation = load_observation(folder / "observation.npz")
    return _generate_seeds(Registry.discover(), generator, config, task, observation, seeds, folder, frames, fps,
                           set(sheet_seeds))


def _observation(registry: Registry, task: TaskSpec, simulator: str, width: int | None,
                 height: int | None) -> tuple[TaskSpec, Observation]:
    """The task with its first camera at the asked size, and that camera's render."""
    if not task.scene.cameras:
        raise BadInputError(f"task '{task.name}' has no camera in its scene", "add a camera to the scene to render the observation")
    camera = task.scene.cameras[0]
    if width is not None or height is not None:
        W, H = width or camera.width, height or camera.height
        if W < 1 or H < 1:
            raise BadInputError(f"--width/--height must be positive, got {W}x{H}")
        update: dict[str, Any] = {"width": W, "height": H}
        if camera.pinhole is not None:
            sx, sy = W / camera.width, H / camera.height
            k = camera.pinhole
            update["pinhole"] = k.model_copy(update={"fx": k.fx * sx, "fy": k.fy * sy, "cx": k.cx * sx, "cy": k.cy * sy})
        camera = camera.model_copy(update=update)
        scene = task.scene.model_copy(update={"cameras": (camera, *task.scene.cameras[1:])})
        task = task.model_copy(update={"scene": scene})
    twin = registry.create(Kind.SIMULATOR, simulator)
    twin.load(task.scene)
    observation = twin.render(camera.name)
    close = getattr(twin, "close", None)
    if callable(close):
        close()
    return task, observation


@app.command("generate")
def generate(
    ctx: typer.Context,
    task: str = typer.Argument(..., help="Task name from an installed suite, or a task YAML file.", show_default=False),
    generator: str = typer.Option(..., "--generator", help="VideoGenerator plugin name (e.g. scripted)."),
    seeds: str = typer.Option("0-19", "--seeds", help="Seeds: 0-19, 3 or 0,2,5-7."),
    out: Path = typer.Option(..., "--out", help="Folder for the videos and the contact sheet."),
    settings: list[str] = typer.Option([], "--set", help="Generator config field: key=value, value as YAML (repeatable)."),
    width: int | None = typer.Option(None, "--width", help="Image width (px); default: the scene camera's."),
    height: int | None = typer.Option(None, "--height", help="Image height (px); default: the scene camera's."),
    frames: int = typer.Option(121, "--frames", help="Frames per video."),
    fps: float = typer.Option(24.0, "--fps", help="Frames per second."),
    simulator: str = typer.Option("mujoco", "--simulator", help="Simulator plugin that renders the observation."),
    jobs: int = typer.Option(
        0, "--jobs", min=0,
        help="Worker processes (0 = one per CPU core); with more than one, workers find plugins from the environment.",
    ),
) -> None:
    """Generate one video per seed and a contact sheet; print a JSON summary."""
    import cv2

    from caster_core.tasks import resolve_task

    started = time.perf_counter()
    keep_freed_memory()
    registry = state(ctx).registry
    seed_list = parse_seeds(seeds)
    if frames < 1 or not (math.isfinite(fps) and fps > 0):
        raise BadInputError(f"--frames {frames} / --fps {fps}: need at least 1 frame and a positive fps")
    spec = registry.get(Kind.VIDEO_GENERATOR, generator)
    config = spec.validate_config(parse_settings(settings)).model_dump(mode="json")
    resolved, observation = _observation(
        registry, resolve_task(Path(task) if task.endswith((".yaml", ".yml")) else task, registry), simulator, width, height
    )
    out.mkdir(parents=True, exist_ok=True)
    sheet_seeds = seed_list[:SHEET_ROWS]
    workers = min(len(seed_list), jobs or os.cpu_count() or 1)
    if workers <= 1:
        rows = _generate_seeds(registry, generator, config, resolved, observation, seed_list, out, frames, fps, set(sheet_seeds))
    else:
        import multiprocessing

        from caster_core.pipeline.artifacts import save_observation
        from caster_core.pipeline.rundir import write_text

        save_observation(out, observation)
        write_text(out / "task.yaml", yaml.safe_dump(resolved.model_dump(mode="json"), sort_keys=False))
        chunks = [seed_list[i::workers] for i in range(workers)]
        # Mesa's llvmpipe renders with one thread per core by default: with one process per
        # core, more threads only contend (measured: 35 s -> 29 s for 20 videos on 2 cores).
        os.environ.setdefault("LP_NUM_THREADS", "1")
        rows = {}
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for part in pool.map(_worker, [(generator, config, c, str(out), frames, fps, sheet_seeds) for c in chunks]):
                rows.update(part)
    path = out / "contact_sheet.png"
    sheet = np.concatenate([rows[seed] for seed in sheet_seeds], axis=0)
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    finished = time.perf_counter()
    typer.echo(json.dumps({
        "task": resolved.name,
        "generator": generator,
        "videos": len(seed_list),
        "size": [observation.intrinsics.width, observation.intrinsics.height],
        "frames": frames,
        "fps": fps,
        "workers": workers,
        "seconds": round(finished - started, 3),
        "seconds_per_video": round((finished - started) / len(seed_list), 3),
        "out": str(out),
        "contact_sheet": str(path),
    }))
