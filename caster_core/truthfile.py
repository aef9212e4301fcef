"""Ground-truth sidecar files of synthetic videos (:class:`~caster_core.types.GroundTruth`).

``<stem>.truth.npz`` holds the arrays (``object_poses`` (T, M, 7), ``nominal_poses``,
``hand_poses`` (T, 7), ``hand_visible`` (T,), ``flag/<label>`` (T,) per error label) and
``<stem>.truth.json`` the rest (object names, knobs, wrong_goal, metadata, and per label the
frames where it is set). They sit next to the video for evaluation; nothing that runs a
tracker or validator reads them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from caster_core.pipeline.rundir import read_json, write_json, write_npz
from caster_core.types import GroundTruth

__all__ = ["save_truth", "load_truth", "truth_paths"]


def truth_paths(folder: Path, stem: str) -> tuple[Path, Path]:
    """``(<stem>.truth.npz, <stem>.truth.json)`` in ``folder``."""
    return folder / f"{stem}.truth.npz", folder / f"{stem}.truth.json"


def save_truth(folder: Path, stem: str, truth: GroundTruth) -> list[Path]:
    """Write ``truth`` atomically; returns the two files."""
    npz, meta = truth_paths(folder, stem)
    arrays = {
        "object_poses": truth.object_poses,
        "nominal_poses": truth.nominal_poses,
        "hand_poses": truth.hand_poses,
        "hand_visible": truth.hand_visible,
    }
    arrays.update({f"flag/{label}": flag for label, flag in truth.error_flags.items()})
    write_npz(npz, **arrays)
    write_json(meta, {
        "object_names": list(truth.object_names),
        "num_frames": truth.num_frames,
        "wrong_goal": truth.wrong_goal,
        "knobs": json.loads(json.dumps(dict(truth.knobs))),
        "error_frames": {label: np.flatnonzero(flag).tolist() for label, flag in truth.error_flags.items()},
        "metadata": json.loads(json.dumps(dict(truth.metadata))),
    })
    return [npz, meta]


def load_truth(folder: Path, stem: str) -> GroundTruth:
    """Read back what :func:`save_truth` wrote."""
    npz, meta_path = truth_paths(folder, stem)
    meta = read_json(meta_path)
    with np.load(npz) as data:
        flags = {key.split("/", 1)[1]: data[key] for key in data.files if key.startswith("flag/")}
        return GroundTruth(
            object_names=tuple(meta["object_names"]), object_poses=data["object_poses"],
            nominal_poses=data["nominal_poses"], hand_poses=data["hand_poses"], hand_visible=data["hand_visible"],
            error_flags=flags, knobs=meta["knobs"], wrong_goal=meta["wrong_goal"], metadata=meta["metadata"],
        )
