"""File formats of the run directory's artifacts. Each ``save_*`` writes atomically and returns
the files it wrote; each ``load_*`` reads them back. Downstream stages always read what was
saved, so a resumed run sees exactly what a fresh run sees.

- observation: ``observation.npz`` (``rgb``, ``depth``, ``K``, ``size``, ``X_WC``, optional
  ``segmentation`` and ``labels``) and ``observation.png`` to look at;
- video: ``<stem>.mp4`` (frames), ``<stem>.json`` (fps, provenance), ``<stem>.depth.npz``
  when the video has depth (:mod:`caster_core.depthfile`: uint16 mm when the provenance says
  ``depth: metric``, else float16);
- verdict: ``<stem>.json``; tracks: ``<stem>.npz`` with ``<object>/poses_W`` (T, 7),
  ``<object>/visibility`` (T,), ``<object>/confidence`` (T,); masks: ``<stem>.npz`` bool (H, W)
  per object; feature reference: ``reference.npz`` plus ``reference.json``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.depthfile import kind_of, load_depth, save_depth
from caster_core.errors import BadInputError, MissingFileError
from caster_core.pipeline.rundir import atomic_path, read_json, write_json, write_npz
from caster_core.types import (
    CameraIntrinsics,
    FeatureReference,
    ObjectTrack,
    Observation,
    Relation,
    Verdict,
    Video,
)
from caster_core.videofile import read_video, write_mp4


def save_observation(folder: Path, observation: Observation) -> list[Path]:
    import cv2

    arrays: dict[str, NDArray] = dict(
        rgb=observation.rgb,
        depth=observation.depth,
        K=observation.intrinsics.K,
        size=np.array([observation.intrinsics.width, observation.intrinsics.height]),
        X_WC=observation.X_WC,
    )
    if observation.segmentation is not None:
        arrays["segmentation"] = observation.segmentation
        arrays["labels"] = np.array(json.dumps({str(k): v for k, v in observation.labels.items()}))
    npz, png = folder / "observation.npz", folder / "observation.png"
    write_npz(npz, **arrays)
    with atomic_path(png) as tmp:
        cv2.imwrite(str(tmp), cv2.cvtColor(observation.rgb, cv2.COLOR_RGB2BGR))
    return [npz, png]


OBSERVATION_HINT = "an observation .npz holds rgb, depth, K and X_WC (docs/observation-format.md)"


def _observation_depth(data: Any, path: Path) -> NDArray[np.float32]:
    """``depth`` in metres: float as it is, or integer units times ``depth_scale`` (m per unit)."""
    depth = data["depth"]
    if np.issubdtype(depth.dtype, np.floating):
        if "depth_scale" in data:
            raise BadInputError(f"observation {path}: depth is {depth.dtype} metres and also has a depth_scale",
                                "drop depth_scale: it is for integer depth units (uint16 as cameras write it)")
        return depth.astype(np.float32, copy=False)
    if not np.issubdtype(depth.dtype, np.integer):
        raise BadInputError(f"observation {path}: depth is {depth.dtype}", "store depth as float metres or uint16 units with depth_scale")
    if "depth_scale" not in data:
        raise BadInputError(
            f"observation {path}: depth is {depth.dtype} units without depth_scale",
            "add depth_scale, metres per unit (0.001 for millimetres, as RealSense and Azure Kinect write depth), "
            "or store depth as float metres",
        )
    raw = np.asarray(data["depth_scale"], dtype=float)
    scale = float(raw.reshape(-1)[0]) if raw.size == 1 else float("nan")
    if not (np.isfinite(scale) and scale > 0):
        raise BadInputError(f"observation {path}: depth_scale must be one number > 0 (metres per unit), got {raw.tolist()}",
                            "0.001 for depth in millimetres")
    return (depth.astype(np.float64) * scale).astype(np.float32)


def load_observation(path: Path) -> Observation:
    """An observation from an ``.npz`` (docs/observation-format.md): ``rgb`` ``uint8 (H, W, 3)``,
    ``depth`` ``(H, W)`` in metres (float) or in integer units with ``depth_scale`` (m per
    unit), 0 where unknown, ``K`` ``(3, 3)``, ``X_WC`` ``(4, 4)``, and optionally
    ``segmentation`` ``int (H, W)`` with ``labels`` (JSON: id -> object name)."""
    if not path.is_file():
        raise MissingFileError(f"observation file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("rgb", "depth", "K", "X_WC") if k not in data]
            if missing:
                raise BadInputError(f"observation {path} lacks {missing}", OBSERVATION_HINT)
            rgb, K = data["rgb"], np.asarray(data["K"], float)
            if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
                raise BadInputError(f"observation {path}: rgb must be uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}", OBSERVATION_HINT)
            if K.shape != (3, 3):
                raise BadInputError(f"observation {path}: K must be (3, 3), got {K.shape}", OBSERVATION_HINT)
            intrinsics = CameraIntrinsics(
                fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                width=int(rgb.shape[1]), height=int(rgb.shape[0]),
            )
            labels = {int(k): v for k, v in json.loads(str(data["labels"])).items()} if "labels" in data else {}
            return Observation(
                rgb=rgb, depth=_observation_depth(data, path), intrinsics=intrinsics, X_WC=data["X_WC"],
                segmentation=data["segmentation"] if "segmentation" in data else None, labels=labels,
            )
    except (OSError, ValueError) as exc:
        raise BadInputError(f"cannot read observation {path}: {exc}", OBSERVATION_HINT) from exc


def save_video(folder: Path, stem: str, video: Video) -> list[Path]:
    mp4, meta = folder / f"{stem}.mp4", folder / f"{stem}.json"
    with atomic_path(mp4) as tmp:
        write_mp4(tmp, video.frames, video.fps)
    files = [mp4]
    if video.depth is not None:
        depth = folder / f"{stem}.depth.npz"
        save_depth(depth, video.depth, kind_of(video.provenance))
        files.append(depth)
    write_json(meta, {"fps": video.fps, "num_frames": video.num_frames, "provenance": dict(video.provenance)})
    return [*files, meta]


def load_video(folder: Path, stem: str) -> Video:
    meta = read_json(folder / f"{stem}.json")
    frames, _ = read_video(folder / f"{stem}.mp4")
    depth_path = folder / f"{stem}.depth.npz"
    depth = load_depth(depth_path) if depth_path.is_file() else None
    for array in (frames, depth):  # freshly read: the Video takes them without a copy
        if array is not None:
            array.setflags(write=False)
    return Video(frames=frames, fps=meta["fps"], depth=depth, provenance=meta["provenance"])


def save_verdict(folder: Path, stem: str, verdict: Verdict) -> list[Path]:
    path = folder / f"{stem}.json"
    write_json(path, {"score": verdict.score, "passed": verdict.passed, "reasons": list(verdict.reasons)})
    return [path]


def load_verdict(folder: Path, stem: str) -> Verdict:
    data = read_json(folder / f"{stem}.json")
    return Verdict(score=data["score"], passed=data["passed"], reasons=tuple(data["reasons"]))


def save_tracks(folder: Path, stem: str, tracks: Mapping[str, ObjectTrack]) -> list[Path]:
    arrays: dict[str, NDArray] = {}
    for name, track in tracks.items():
        arrays[f"{name}/poses_W"] = track.poses_W
        arrays[f"{name}/visibility"] = track.visibility
        arrays[f"{name}/confidence"] = track.confidence
    path = folder / f"{stem}.npz"
    write_npz(path, **arrays)
    return [path]


def load_tracks(folder: Path, stem: str) -> dict[str, ObjectTrack]:
    with np.load(folder / f"{stem}.npz") as data:
        names = sorted({key.rsplit("/", 1)[0] for key in data.files})
        return {
            n: ObjectTrack(poses_W=data[f"{n}/poses_W"], visibility=data[f"{n}/visibility"], confidence=data[f"{n}/confidence"])
            for n in names
        }


def save_masks(folder: Path, stem: str, masks: Mapping[str, NDArray[np.bool_]]) -> list[Path]:
    path = folder / f"{stem}.npz"
    write_npz(path, **{name: np.asarray(mask, dtype=bool) for name, mask in masks.items()})
    return [path]


def load_masks(folder: Path, stem: str) -> dict[str, NDArray[np.bool_]]:
    with np.load(folder / f"{stem}.npz") as data:
        return {name: data[name] for name in data.files}


def save_reference(folder: Path, stem: str, reference: FeatureReference) -> list[Path]:
    npz, meta = folder / f"{stem}.npz", folder / f"{stem}.json"
    write_npz(npz, reference=reference.reference, weights=reference.weights)
    relations = [{"target": r.target, "context": r.context, "dimensions": list(r.dimensions)} for r in reference.relations]
    write_json(meta, {"relations": relations, "metadata": dict(reference.metadata)})
    return [npz, meta]


def load_reference(folder: Path, stem: str) -> FeatureReference:
    meta = read_json(folder / f"{stem}.json")
    with np.load(folder / f"{stem}.npz") as data:
        return FeatureReference(
            reference=data["reference"],
            weights=data["weights"],
            relations=tuple(Relation(r["target"], r["context"], tuple(r["dimensions"])) for r in meta["relations"]),
            metadata=meta["metadata"],
        )
