"""The basin of attraction of the CEM methods: success versus a known error in what the videos show.

The bound behind video seeding (docs/bench.md, "The basin of attraction"): a run succeeds when
its feature trajectories lie within ``rho`` of the truth, so with videos whose feature error has
second moment ``sigma^2``, ``P[seeded in basin] >= 1 - sigma^2 / rho^2``. This benchmark measures
``rho`` instead of assuming it, per task and method:

1. ``--videos`` ideal videos (the method files' generator at profile ``ideal``, seeds
   ``--first-seed``.., never the bench's 0..19); their truth sidecars give the tracks of every
   object, perception bypassed.
2. Each handled object's pose is perturbed from the frame it starts to move, by a known amount
   ``e`` (m) per kind (``--kinds``, ``--errors``), a turn counting as the motion of a point
   ``LEVER_M`` = 0.1 m from the object's origin: ``offset`` a constant horizontal displacement of
   ``e`` in a random direction and a turn of ``e / LEVER_M`` rad about a random axis, eased in
   over the first second of the motion; ``noise`` smooth noise (Gaussian, low-passed over
   0.15 s) of RMS ``e``; ``warp`` a time warp ``t -> t + A sin(pi (t - t0) / (T - 1 - t0))`` of
   RMS displacement ``e`` (capped where time would run backwards). Each video draws its own.
3. The method runs on the perturbed tracks as its pipeline would: Mimic fits its reference on
   run ``r``'s video alone, CASTER on all the videos; run ``r`` is seeded from video ``r``; the
   CEM budget, transfer settings and evaluation worlds are the method file's.
4. The x axis is the *measured* feature error of the video a run is seeded from
   (``seed_error_m``): the method's features of that one video against the same on its
   unperturbed tracks, RMS over frames (m). The run's seed comes from that video, and the CEM is
   a local search around it, so this is what puts a run in the basin or not. Each run also
   records ``reference_error_m``, the error of the reference its cost is scored against
   (weighted by the reference's own weights): the same for Mimic; for CASTER the aggregate's,
   which is small where the videos disagree because those frames weigh little. ``rho``: where
   a non-increasing fit of success versus the seed error (all kinds pooled) falls to half its
   value at zero error; ``rho_m_by_kind`` the same per kind (with the unperturbed cell).

With ``--bench DIR`` (a finished ``caster bench`` folder) every bench run's seed and reference
errors are measured the same way against its videos' error-free motion (``nominal_poses`` of
the truth sidecars: video error and tracking error together) and placed on the same figure,
with ``sigma`` (of the seed errors), the bound and the bench's success.

Writes ``OUT/<task>/basin.json`` and ``basin.png`` (``--resume`` keeps a cell's finished runs
when its ``cell.key``, a hash of the method spec and the cell's tracks, still matches),
prints a table, and as its last line one JSON object.

    MUJOCO_GL=egl .venv/bin/python benchmarks/basin.py --tasks banana_in_pan [--methods mimic,caster]
        [--kinds offset,noise,warp] [--errors 0.01,0.02,0.04,0.08,0.16] [--videos 3] [--first-seed 200]
        [--bench runs/bench] [--out runs/basin] [--resume]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("offset", "noise", "warp")
EASE_S = 1.0
LEVER_M = 0.1  # a turn of a rad counts as LEVER_M * a metres: the motion of a point 10 cm from the origin
NOISE_SMOOTHING_S = 0.15

F = NDArray[np.float64]
Tracks = dict[str, Any]  # object name -> ObjectTrack


# --- perturbations ---------------------------------------------------------------------------


def motion_start(poses: F, threshold_m: float) -> int | None:
    """The first frame at which ``poses`` ``(T, 7)`` is ``threshold_m`` from its start (:func:`pose_distance_m`)."""
    moved = np.flatnonzero(pose_distance_m(poses, np.repeat(poses[:1], len(poses), axis=0)) > threshold_m)
    return int(moved[0]) if moved.size else None


def pose_distance_m(a: F, b: F) -> F:
    """Per frame ``(T,)`` distance (m) of poses ``a`` and ``b`` ``(T, 7)``: the origins' distance
    and the turn between them, counted as the motion of a point ``LEVER_M`` from the origin."""
    from caster_core.geometry import quat_angle

    return np.sqrt(np.sum((a[:, :3] - b[:, :3]) ** 2, axis=1) + (LEVER_M * quat_angle(a[:, 3:], b[:, 3:])) ** 2)


def _rms(a: F, b: F, t0: int) -> float:
    return float(np.sqrt(np.mean(pose_distance_m(a, b)[t0:] ** 2)))


def _moved(poses: F, dp: F, rotvec: F) -> F:
    from caster_core.geometry import normalize_quat, quat_from_rotvec, quat_multiply

    return np.concatenate([poses[:, :3] + dp, normalize_quat(quat_multiply(quat_from_rotvec(rotvec), poses[:, 3:]))], axis=1)


def _warped(poses: F, t0: int, amplitude: float) -> F:
    from caster_core.geometry import normalize_quat

    T = len(poses)
    t = np.arange(T, dtype=float)
    tau = t.copy()
    tau[t0:] = np.clip(t[t0:] + amplitude * np.sin(np.pi * (t[t0:] - t0) / max(T - 1 - t0, 1)), 0, T - 1)
    i = np.minimum(np.floor(tau).astype(int), T - 2)
    f = (tau - i)[:, None]
    q0, q1 = poses[i, 3:], poses[i + 1, 3:]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
    return np.concatenate([(1 - f) * poses[i, :3] + f * poses[i + 1, :3], normalize_quat((1 - f) * q0 + f * q1)], axis=1)


def perturb_poses(poses: F, kind: str, error_m: float, t0: int, fps: float, rng: np.random.Generator) -> F:
    """``poses`` ``(T, 7)`` with a ``kind`` perturbation of RMS size ``error_m`` (:func:`pose_distance_m`)
    from frame ``t0``; an ``offset`` is ``error_m`` and ``error_m / LEVER_M`` rad once eased in."""
    T = len(poses)
    if error_m == 0.0 or t0 >= T - 1:
        return poses.copy()
    ease = np.clip((np.arange(T) - t0) / (EASE_S * fps), 0.0, 1.0)
    ease = (ease * ease * (3 - 2 * ease))[:, None]
    if kind == "offset":
        angle = rng.uniform(0, 2 * np.pi)
        axis = rng.standard_normal(3)
        return _moved(poses, error_m * ease * np.array([np.cos(angle), np.sin(angle), 0.0]),
                      (error_m / LEVER_M) * ease * axis / np.linalg.norm(axis))
    if kind == "noise":
        width = NOISE_SMOOTHING_S * fps
        kernel = np.exp(-0.5 * (np.arange(-3 * int(width) - 1, 3 * int(width) + 2) / width) ** 2)
        white = rng.standard_normal((T, 6))
        smooth = np.stack([np.convolve(white[:, i], kernel / kernel.sum(), mode="same") for i in range(6)], axis=1) * ease
        scale = error_m / max(float(np.sqrt(np.mean(np.sum(smooth[t0:] ** 2, axis=1)))), 1e-12)  # exact below a half turn
        return _moved(poses, scale * smooth[:, :3], scale * smooth[:, 3:] / LEVER_M)
    if kind == "warp":
        sign = 1.0 if rng.random() < 0.5 else -1.0
        low, high = 0.0, 0.9 * (T - 1 - t0) / np.pi  # beyond (T - 1 - t0) / pi time would run backwards
        if _rms(_warped(poses, t0, sign * high), poses, t0) <= error_m:
            return _warped(poses, t0, sign * high)
        for _ in range(40):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if _rms(_warped(poses, t0, sign * mid), poses, t0) < error_m else (low, mid)
        return _warped(poses, t0, sign * 0.5 * (low + high))
    raise SystemExit(f"--kinds: unknown kind {kind!r}; choose from {', '.join(KINDS)}")


def perturb_tracks(tracks: Tracks, objects: Sequence[str], kind: str, error_m: float, fps: float,
                   rng: np.random.Generator, threshold_m: float) -> Tracks:
    """``tracks`` with each of ``objects`` perturbed (:func:`perturb_poses`) once it moves."""
    from caster_core.types import ObjectTrack

    out = dict(tracks)
    for name in objects:
        track = tracks[name]
        t0 = motion_start(track.poses_W, threshold_m)
        if t0 is None:
            continue
        out[name] = ObjectTrack(perturb_poses(track.poses_W, kind, error_m, t0, fps, rng), track.visibility, track.confidence)
    return out


def truth_tracks(poses: F, names: Sequence[str]) -> Tracks:
    """Tracks ``name -> ObjectTrack`` of truth poses ``(T, M, 7)``: every frame visible, confidence 1."""
    from caster_core.types import ObjectTrack

    T = poses.shape[0]
    return {name: ObjectTrack(poses[:, m], np.ones(T, bool), np.ones(T)) for m, name in enumerate(names)}


# --- measuring -------------------------------------------------------------------------------


def feature_error_m(reference: Any, truth: Any) -> float:
    """RMS distance (m) of ``reference.reference`` ``(T, k)`` from ``truth.reference``, each frame
    weighted by ``reference.weights`` (what the method's cost sees)."""
    distance2 = np.sum((np.asarray(reference.reference) - np.asarray(truth.reference)) ** 2, axis=1)
    weights = np.asarray(reference.weights)
    if weights.sum() <= 0:
        weights = np.ones_like(weights)
    return float(np.sqrt(np.sum(weights * distance2) / np.sum(weights)))


def non_increasing(y: Sequence[float], w: Sequence[float]) -> F:
    """The weighted least-squares non-increasing fit of ``y`` (pool adjacent violators)."""
    blocks: list[list[float]] = []  # [weighted mean, weight, count]
    for value, weight in zip(y, w, strict=True):
        blocks.append([float(value), float(weight), 1])
        while len(blocks) > 1 and blocks[-2][0] < blocks[-1][0]:
            (m1, w1, n1), (m2, w2, n2) = blocks[-2], blocks.pop()
            blocks[-1] = [(m1 * w1 + m2 * w2) / (w1 + w2), w1 + w2, n1 + n2]
    return np.concatenate([np.full(int(n), m) for m, _, n in blocks]) if blocks else np.zeros(0)


def estimate_rho(errors: Sequence[float], successes: Sequence[float], weights: Sequence[float]) -> float | None:
    """The error (m) at which the non-increasing fit of success versus error falls to half its
    value at the smallest error, interpolated linearly; None if it never does."""
    order = np.argsort(errors, kind="stable")
    x = np.asarray(errors, float)[order]
    fit = non_increasing(np.asarray(successes, float)[order], np.asarray(weights, float)[order])
    if len(fit) == 0 or fit[0] <= 0:
        return None
    half = 0.5 * fit[0]
    below = np.flatnonzero(fit < half)
    if not below.size:
        return None
    i = int(below[0])
    if i == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[i - 1], x[i], fit[i - 1], fit[i]
    return float(x0 + (y0 - half) / (y0 - y1) * (x1 - x0)) if y0 != y1 else float(x1)


# --- running ---------------------------------------------------------------------------------


class Method:
    """One method file's plugins for one task, as its pipeline would build them."""

    def __init__(self, name: str, task_name: str, registry: Any, pipelines: Path) -> None:
        from caster_core.pipeline.spec import load_pipeline
        from caster_core.tasks import resolve_task

        self.name = name
        self.resolved = load_pipeline(pipelines / f"{name}.yaml", registry, [f"task={task_name}"])
        spec = self.resolved.spec
        task = resolve_task(spec.task, registry)
        clock = spec.clock or task.clock
        self.task = task.model_copy(update={"clock": clock, "horizon_s": min(task.horizon_s, clock.duration_s)})
        stages = {key: self.resolved.stage(key) for key in ("simulator", "video_generator", "feature_extractor", "optimizer")}
        missing = [key for key, plan in stages.items() if plan is None]
        if missing:
            raise SystemExit(f"--methods: {name}.yaml has no {', '.join(missing)} stage; the basin needs a searching method")
        self.plans = stages
        self.single_video = "single_video" in stages["feature_extractor"].spec.capabilities

    def create(self, key: str) -> Any:
        plan = self.plans[key]
        return plan.spec.create(plan.config)

    def fit(self, extractor: Any, tracks: Sequence[Tracks]) -> Any:
        return extractor.fit(list(tracks), self.task)


def ideal_truth(method: Method, seeds: Sequence[int], cache: Path) -> list[Tracks]:
    """The truth tracks of ideal videos ``seeds`` of the method's generator (cached in ``cache``)."""
    from caster_core.truthfile import load_truth, save_truth

    cache.mkdir(parents=True, exist_ok=True)
    plan = method.plans["video_generator"]
    generator = None
    out = []
    for seed in seeds:
        stem = f"seed_{seed:03d}"
        if not (cache / f"{stem}.truth.npz").is_file():
            if generator is None:
                if "ground_truth" not in plan.spec.capabilities or "profile" not in type(plan.config).model_fields:
                    raise SystemExit(f"{method.name}.yaml's video generator '{plan.spec.name}' has no ideal profile with ground truth")
                config = type(plan.config).model_validate({**plan.config.model_dump(), "profile": "ideal"})
                generator = plan.spec.create(config)
                simulator = method.create("simulator")
                simulator.load(method.task.scene)
                observation = simulator.render(method.task.scene.cameras[0].name)
            _, truth = generator.generate_with_truth(method.task, observation, seed, method.task.clock.num_frames,
                                                     method.task.clock.fps)
            save_truth(cache, stem, truth)
        truth = load_truth(cache, stem)
        out.append(truth_tracks(truth.object_poses, truth.object_names))
    return out


def run_cell(method: Method, tracks: Sequence[Tracks], truths: Sequence[Tracks], folder: Path, resume: bool) -> dict[str, Any]:
    """Every run of ``method`` on the perturbed ``tracks`` (one per video); per run its success
    rate and the measured feature error against the unperturbed ``truths``."""
    from caster_core.pipeline import transfer as tr
    from caster_core.pipeline.rundir import content_hash, read_json

    folder.mkdir(parents=True, exist_ok=True)
    task, spec = method.task, method.resolved.spec
    # what the cached runs were made from: a --resume with other tracks or settings starts afresh
    key = content_hash(method.resolved.to_data(), [{n: t.poses_W.tolist() for n, t in v.items()} for v in tracks])
    key_file = folder / "cell.key"
    if not (resume and key_file.is_file() and key_file.read_text() == key):
        for old in folder.glob("run_*"):
            old.unlink()
        key_file.write_text(key)
    extractor = method.create("feature_extractor")
    references = [method.fit(extractor, [t]) for t in tracks]
    seed_errors = [feature_error_m(ref, method.fit(extractor, [truth])) for ref, truth in zip(references, truths, strict=True)]
    if method.single_video:
        shared, errors = references[0], seed_errors  # each run fits its own reference: its seed's video
    else:
        shared = method.fit(extractor, tracks)
        errors = [feature_error_m(shared, method.fit(extractor, truths))] * len(tracks)
    todo = [r for r in range(len(tracks)) if not (resume and (folder / f"{tr.run_item(r)}.json").is_file())]
    if todo:
        twin = method.create("simulator")
        twin.load(task.scene)
        optimizer = method.create("optimizer")
        ctx = tr.TransferContext(
            task=task, judged=task, transfer=spec.transfer, seed=spec.seed, videos=tuple(range(len(tracks))),
            tracks=dict(enumerate(tracks)), reference=shared, twin=twin, feature_extractor=extractor,
            new_simulator=lambda: method.create("simulator"),
            fit_one=(lambda t: extractor.fit([t], task)) if method.single_video else None,
            searches="search" in method.plans["optimizer"].spec.capabilities,
        )
        for r in todo:
            tr.run_transfer(ctx, optimizer, r, folder)
    runs = []
    for r, error in enumerate(errors):
        record = read_json(folder / f"{tr.run_item(r)}.json")
        runs.append({"run": r, "seed_error_m": seed_errors[r], "reference_error_m": error,
                     "success_rate": float(record["success_rate"]),
                     "executions": len(record["executions"]), "status": record["status"],
                     "failures": [x["failure"] for x in record["executions"]]})
    return {"runs": runs, "success": float(np.mean([x["success_rate"] for x in runs])),
            "seed_error_m": float(np.mean(seed_errors)), "reference_error_m": float(np.mean(errors))}


def bench_errors(method: Method, run_dir: Path) -> list[dict[str, Any]]:
    """Each run of a bench run directory: its video, its feature error against the videos'
    error-free motion (the truth sidecars' ``nominal_poses``) and its success rate."""
    from caster_core.pipeline.artifacts import load_reference
    from caster_core.pipeline.rundir import read_json
    from caster_core.truthfile import load_truth

    if not (run_dir / "summary.json").is_file():
        raise SystemExit(f"--bench: {run_dir} holds no finished run; run `caster bench` first or drop --bench")
    extractor = method.create("feature_extractor")

    def nominal(seed: int) -> Tracks:
        truth = load_truth(run_dir / "video_generator", f"seed_{seed:03d}")
        return truth_tracks(truth.nominal_poses, truth.object_names)

    records = [read_json(p) for p in sorted((run_dir / "optimizer").glob("run_[0-9][0-9][0-9].json"))]
    from caster_core.pipeline.artifacts import load_tracks

    shared = None
    if not method.single_video:
        kept = read_json(run_dir / "summary.json")["kept"]
        shared = feature_error_m(load_reference(run_dir / "feature_extractor", "reference"),
                                 method.fit(extractor, [nominal(s) for s in kept]))
    out = []
    for record in records:
        video = record.get("video_seed")
        if video is None:
            continue
        truth = method.fit(extractor, [nominal(video)])
        seed = feature_error_m(method.fit(extractor, [load_tracks(run_dir / "tracker", f"seed_{video:03d}")]), truth)
        if shared is None:
            error = feature_error_m(load_reference(run_dir / "optimizer", f"run_{record['run']:03d}.reference"), truth)
        else:
            error = shared
        out.append({"run": record["run"], "video_seed": video, "seed_error_m": seed, "reference_error_m": error,
                    "success_rate": float(record.get("success_rate", 0.0))})
    return out


def summarize(cells: Mapping[str, Any], bench: Sequence[Mapping[str, Any]] | None) -> dict[str, Any]:
    """rho from the sweep's runs; with ``bench``, sigma, the bound and the bench's success."""
    def rho_of(chosen: list[Mapping[str, Any]]) -> float | None:
        runs = [x for cell in chosen for x in cell["runs"]]
        return estimate_rho([x["seed_error_m"] for x in runs], [x["success_rate"] for x in runs],
                            [x["executions"] or 1 for x in runs])

    rho = rho_of(list(cells.values()))
    kinds = sorted({c["kind"] for c in cells.values()} - {"none"})
    out: dict[str, Any] = {
        "rho_m": rho, "success_at_zero": cells["none_0mm"]["success"] if "none_0mm" in cells else None,
        # the kinds apart: a time warp that keeps the goal costs less than an offset of the same size
        "rho_m_by_kind": {k: rho_of([c for c in cells.values() if c["kind"] in (k, "none")]) for k in kinds},
    }
    if bench:
        sigma2 = float(np.mean([x["seed_error_m"] ** 2 for x in bench]))
        out.update(sigma_m=float(np.sqrt(sigma2)),
                   bound=(max(0.0, 1 - sigma2 / rho**2) if rho else None),
                   share_within_rho=(float(np.mean([x["seed_error_m"] <= rho for x in bench])) if rho else None),
                   bench_success=float(np.mean([x["success_rate"] for x in bench])), bench_runs=len(bench))
    return out


def figure(task: str, results: Mapping[str, Any], path: Path) -> None:
    """Success versus the seed video's measured feature error, one line per method and kind, and
    the share of the bench's runs per error bin."""
    from caster_core import plots

    series = []
    top = max([c["seed_error_m"] for r in results.values() for c in r["cells"].values()]
              + [x["seed_error_m"] for r in results.values() for x in r.get("bench") or []] + [0.01])
    for name, result in results.items():
        zero = [c for c in result["cells"].values() if c["kind"] == "none"]
        for kind in sorted({c["kind"] for c in result["cells"].values()} - {"none"}):
            cells = sorted(zero + [c for c in result["cells"].values() if c["kind"] == kind], key=lambda c: c["seed_error_m"])
            series.append((f"{name} {kind}", [100 * c["seed_error_m"] for c in cells], [c["success"] for c in cells]))
        bench = result.get("bench")
        if bench:
            edges = np.linspace(0, top, 11)
            counts, _ = np.histogram([x["seed_error_m"] for x in bench], bins=edges)
            centres = 100 * 0.5 * (edges[1:] + edges[:-1])
            series.append((f"{name} bench runs", centres, counts / max(1, len(bench))))
    image = plots.line_chart(series, title=f"{task}: success versus the seed video's feature error", x_label="feature error (cm)",
                             y_label="success / share", size=(1000, 560), y_include=(0.0, 1.0))
    plots.save_png(path, image)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", required=True, help="Comma-separated tasks.")
    parser.add_argument("--methods", default="mimic,caster", help="Comma-separated method files (searching methods).")
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"Comma-separated perturbations: {', '.join(KINDS)}.")
    parser.add_argument("--errors", default="0.01,0.02,0.04,0.08,0.16", help="Comma-separated injected errors (m); 0 is always run.")
    parser.add_argument("--videos", type=int, default=3, help="Ideal videos (and runs) per cell.")
    parser.add_argument("--first-seed", type=int, default=200, help="First ideal video seed (the bench scores 0..19).")
    parser.add_argument("--bench", type=Path, default=None, help="A finished bench folder whose runs to place on the figure.")
    parser.add_argument("--pipelines", type=Path, default=ROOT / "pipelines", help="Folder of the method files.")
    parser.add_argument("--out", type=Path, default=Path("runs/basin"), help="Output folder.")
    parser.add_argument("--resume", action="store_true", help="Keep finished runs.")
    args = parser.parse_args(argv)

    from caster_core.pipeline.rundir import write_json
    from caster_core.registry import Registry
    from caster_core.seeding import MOVE_THRESHOLD_M

    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        raise SystemExit(f"--kinds: unknown {unknown}; choose from {', '.join(KINDS)}")
    try:
        errors = sorted({float(e) for e in args.errors.split(",") if e} - {0.0})
    except ValueError:
        raise SystemExit(f"--errors: {args.errors!r} is not a comma-separated list of metres") from None
    if any(e < 0 for e in errors) or args.videos < 1:
        raise SystemExit("--errors must be >= 0 and --videos >= 1")
    if args.first_seed < 20:
        raise SystemExit("--first-seed: seeds 0..19 are the bench's; measure the basin on others (default 200)")
    registry = Registry.discover()
    seeds = list(range(args.first_seed, args.first_seed + args.videos))
    cells_wanted = [("none", 0.0)] + [(k, e) for k in kinds for e in errors]
    report: dict[str, Any] = {}
    for task in [t for t in args.tasks.split(",") if t]:
        folder = args.out / task
        if folder.is_dir() and any(folder.iterdir()) and not args.resume:
            raise SystemExit(f"{folder} already holds a basin sweep; pass --resume to continue it, or choose another --out")
        results: dict[str, Any] = {}
        for name in [m for m in args.methods.split(",") if m]:
            method = Method(name, task, registry, args.pipelines)
            truths = ideal_truth(method, seeds, folder / "truth")
            objects = [o for o in method.task.handled_objects if all(o in t for t in truths)]
            cells: dict[str, Any] = {}
            for kind, error in cells_wanted:
                key = f"{kind}_{round(1000 * error)}mm"
                tracks = [perturb_tracks(t, objects, kind, error, method.task.clock.fps,
                                         np.random.default_rng([KINDS.index(kind) + 1 if kind in KINDS else 0, round(1e6 * error), s]),
                                         MOVE_THRESHOLD_M) for t, s in zip(truths, seeds, strict=True)]
                cells[key] = {"kind": kind, "injected_m": error, **run_cell(method, tracks, truths, folder / name / key, args.resume)}
                print(f"{task:22s} {name:8s} {key:14s} seed error {100 * cells[key]['seed_error_m']:6.2f} cm  "
                      f"reference error {100 * cells[key]['reference_error_m']:6.2f} cm  "
                      f"success {100 * cells[key]['success']:5.1f} %", flush=True)
            bench = bench_errors(method, args.bench / task / name) if args.bench is not None else None
            results[name] = {"cells": cells, "bench": bench, "summary": summarize(cells, bench)}
        write_json(folder / "basin.json", {"task": task, "videos": seeds, "kinds": kinds, "errors_m": errors, "methods": results})
        figure(task, results, folder / "basin.png")
        report[task] = {name: r["summary"] for name, r in results.items()}
        for name, r in results.items():
            print(f"{task:22s} {name:8s} " + json.dumps(r["summary"]), flush=True)
    print(json.dumps({"videos": seeds, "kinds": kinds, "errors_m": errors, "tasks": report}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
