"""Demonstrations: what a (scripted or human) teleoperation of the robot records, and its files.

A :class:`Demonstration` is what a learner may read: the robot's own signals on the demo clock
(``T`` frames at ``fps``) and RGB-D frames from one or more calibrated cameras, recorded every
``stride``-th clock frame. It also carries the task (the twin's scene and the goal in words);
the twin is what a deployment builds from its own picture, so the scene's *initial* poses are
fair input, later object poses are not. What only the twin knows over time (object poses,
per-pixel object ids, the script's skill boundaries) is a :class:`DemoTruth`, kept apart, for
scoring only.

Shapes: ``J`` arm joints, ``M`` movable objects, ``F`` recorded camera frames, ``H, W`` image
size. Poses ``[x, y, z, qw, qx, qy, qz]`` in ``W``.

On disk a demonstration is a folder (see :func:`save_demo`)::

    demo.json            format, domain, seed, goal, fps, the task, cameras, provenance
    signals.npz          the robot's signals (float64 arrays, names as the fields below)
    <camera>.mp4         RGB frames (H.264)
    <camera>.depth.npz   metric depth (caster_core.depthfile, millimetres)
    truth.npz            object poses, segmentation ids per camera, skill boundaries
    truth.json           the truth's names (objects, segment names and entities)
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError
from caster_core.specs import TaskSpec
from caster_core.types import CameraIntrinsics, Observation, RolloutBatch, _frozen, _frozen_mapping, _require

F = NDArray[np.float64]

DEMO_FORMAT = 1
"""Version of the demonstration folder format."""

DEMO_FILE = "demo.json"


@dataclass(frozen=True, eq=False)
class CameraStream:
    """One camera's recorded frames.

    ``frame_indices`` ``int (F,)`` the demo-clock frames recorded (increasing); ``rgb``
    ``uint8 (F, H, W, 3)``; ``depth`` ``float32 (F, H, W)`` metres, 0 unknown; ``intrinsics``
    and ``X_WC`` ``(4, 4)`` (OpenCV axes) of the calibrated camera.
    """

    name: str
    frame_indices: NDArray[np.int64]
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    X_WC: F

    def __post_init__(self) -> None:
        index = _frozen(self.frame_indices, np.int64)
        rgb = _frozen(self.rgb, np.uint8)
        depth = _frozen(self.depth, np.float32)
        _require(index.ndim == 1 and index.size > 0 and bool(np.all(np.diff(index) > 0)),
                 f"camera '{self.name}': frame_indices must be increasing (F,), got {index.shape}")
        _require(rgb.shape == (index.size, self.intrinsics.height, self.intrinsics.width, 3),
                 f"camera '{self.name}': rgb must be {(index.size, self.intrinsics.height, self.intrinsics.width, 3)}, got {rgb.shape}")
        _require(depth.shape == rgb.shape[:3], f"camera '{self.name}': depth must be {rgb.shape[:3]}, got {depth.shape}")
        X_WC = _frozen(self.X_WC, np.float64)
        _require(X_WC.shape == (4, 4), f"camera '{self.name}': X_WC must be (4, 4), got {X_WC.shape}")
        for name, value in (("frame_indices", index), ("rgb", rgb), ("depth", depth), ("X_WC", X_WC)):
            object.__setattr__(self, name, value)

    def nearest(self, frame: int) -> int:
        """The position in this stream of the last recorded frame at or before clock frame
        ``frame`` (the first one when ``frame`` precedes them all)."""
        return max(0, int(np.searchsorted(self.frame_indices, int(frame), side="right")) - 1)

    def observation(self, position: int) -> Observation:
        """Recorded frame ``position`` (an index into this stream) as an Observation."""
        return Observation(rgb=self.rgb[position], depth=self.depth[position], intrinsics=self.intrinsics, X_WC=self.X_WC)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded demonstration (see the module docstring).

    Signals on the demo clock, ``T`` rows: ``joint_positions`` ``(T, J)`` rad;
    ``joint_torques`` ``(T, J)`` N m (the arm actuators' torque); ``gripper_width`` ``(T,)`` m
    between the fingers; ``ee_poses`` ``(T, 7)`` the TCP ``X_WT``; ``joint_targets`` ``(T, J)``
    rad and ``gripper_targets`` ``(T,)`` in [0, 1] (1 closed) as commanded. ``goal`` is the
    demonstrated goal in words; ``task`` its task (scene and success predicate).
    """

    domain: str
    seed: int
    goal: str
    task: TaskSpec
    fps: float
    joint_positions: F
    joint_torques: F
    gripper_width: F
    ee_poses: F
    joint_targets: F
    gripper_targets: F
    cameras: tuple[CameraStream, ...]
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _require(self.fps > 0, f"fps must be positive, got {self.fps}")
        q = _frozen(self.joint_positions, np.float64)
        _require(q.ndim == 2 and q.shape[0] > 0, f"joint_positions must be (T, J), got {q.shape}")
        T, J = q.shape
        for name, shape in (("joint_torques", (T, J)), ("gripper_width", (T,)), ("ee_poses", (T, 7)),
                            ("joint_targets", (T, J)), ("gripper_targets", (T,))):
            value = _frozen(getattr(self, name), np.float64)
            _require(value.shape == shape, f"{name} must be {shape}, got {value.shape}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "joint_positions", q)
        cameras = tuple(self.cameras)
        _require(len(cameras) > 0, "a demonstration needs at least one camera")
        _require(len({c.name for c in cameras}) == len(cameras), "camera names must be unique")
        for camera in cameras:
            _require(int(camera.frame_indices[-1]) < T, f"camera '{camera.name}' records frame {int(camera.frame_indices[-1])} of a {T}-frame clock")
        object.__setattr__(self, "cameras", cameras)
        object.__setattr__(self, "provenance", _frozen_mapping(self.provenance))

    @property
    def num_frames(self) -> int:
        return int(self.joint_positions.shape[0])

    @property
    def times_s(self) -> F:
        """Clock times ``(T,)`` s, frame ``t`` at ``t / fps``."""
        return np.arange(self.num_frames) / self.fps

    def camera(self, name: str) -> CameraStream:
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise BadInputError(f"the demonstration has no camera '{name}'", f"it has {[c.name for c in self.cameras]}")


@dataclass(frozen=True)
class SkillSegment:
    """One skill in a demonstration: clock frames ``[start, end)``, a name (``pick``,
    ``place``, ...), the entities (object names) it involves and the ``anchor`` entity whose
    frame its observations and actions are expressed in (one of ``entities``)."""

    name: str
    start: int
    end: int
    entities: tuple[str, ...]
    anchor: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "entities", tuple(self.entities))
        _require(0 <= self.start < self.end, f"segment '{self.name}': needs 0 <= start < end, got [{self.start}, {self.end})")
        _require(self.anchor in self.entities, f"segment '{self.name}': anchor '{self.anchor}' is not one of its entities {self.entities}")

    @property
    def key(self) -> str:
        """The skill this segment is an instance of: ``name[entity,entity]``, entities in
        order, anchor last (``place[mug_short,peg_low_0]``)."""
        return f"{self.name}[{','.join(self.entities)}]"


@dataclass(frozen=True, eq=False)
class DemoTruth:
    """What the twin knew during a demonstration; for scoring, never for learning.

    ``object_names`` the ``M`` movable objects of ``object_poses`` ``(T, M, 7)``;
    ``segmentation`` per camera name ``int32 (F, H, W)``, object index + 1 into
    ``labels_order`` (0 robot, table, background); ``labels_order`` every scene object's name
    in scene order (fixed ones included); ``segments`` the script's skills.
    """

    object_names: tuple[str, ...]
    object_poses: F
    segmentation: Mapping[str, NDArray[np.int32]]
    labels_order: tuple[str, ...]
    segments: tuple[SkillSegment, ...]

    def __post_init__(self) -> None:
        poses = _frozen(self.object_poses, np.float64)
        _require(poses.ndim == 3 and poses.shape[1:] == (len(self.object_names), 7),
                 f"object_poses must be (T, {len(self.object_names)}, 7), got {poses.shape}")
        object.__setattr__(self, "object_poses", poses)
        object.__setattr__(self, "object_names", tuple(self.object_names))
        object.__setattr__(self, "labels_order", tuple(self.labels_order))
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "segmentation", _frozen_mapping({k: _frozen(v, np.int32) for k, v in self.segmentation.items()}))

    def masks(self, camera: str, position: int) -> dict[str, NDArray[np.bool_]]:
        """Per scene object its true mask ``bool (H, W)`` in recorded frame ``position`` of
        ``camera``."""
        ids = self.segmentation[camera][position]
        return {name: ids == index + 1 for index, name in enumerate(self.labels_order)}


@dataclass(frozen=True, eq=False)
class Recording:
    """What a simulator with capability ``record`` logs of one rollout: ``rollout`` the
    rollout (batch of one); ``joint_torques`` ``(T, J)`` N m; ``gripper_width`` ``(T,)`` m;
    ``cameras`` the recorded streams; ``segmentation`` per camera ``int32 (F, H, W)``, scene
    object index + 1 (0 robot, table, background); ``labels_order`` the scene's object names
    in that order."""

    rollout: RolloutBatch
    joint_torques: F
    gripper_width: F
    cameras: tuple[CameraStream, ...]
    segmentation: Mapping[str, NDArray[np.int32]]
    labels_order: tuple[str, ...]

    def __post_init__(self) -> None:
        _require(self.rollout.batch_size == 1, f"a recording holds one rollout, got {self.rollout.batch_size}")
        T, J = self.rollout.joint_positions.shape[1:]
        torques = _frozen(self.joint_torques, np.float64)
        _require(torques.shape == (T, J), f"joint_torques must be {(T, J)}, got {torques.shape}")
        width = _frozen(self.gripper_width, np.float64)
        _require(width.shape == (T,), f"gripper_width must be ({T},), got {width.shape}")
        object.__setattr__(self, "joint_torques", torques)
        object.__setattr__(self, "gripper_width", width)
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "labels_order", tuple(self.labels_order))
        segmentation = {k: _frozen(v, np.int32) for k, v in self.segmentation.items()}
        for stream in self.cameras:
            _require(stream.name in segmentation and segmentation[stream.name].shape == stream.depth.shape,
                     f"camera '{stream.name}': segmentation must be {stream.depth.shape}")
        object.__setattr__(self, "segmentation", _frozen_mapping(segmentation))


# --- files ---------------------------------------------------------------------------------------

_SIGNALS = ("joint_positions", "joint_torques", "gripper_width", "ee_poses", "joint_targets", "gripper_targets")


def _camera_json(stream: CameraStream) -> dict[str, Any]:
    k = stream.intrinsics
    return {"name": stream.name, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height,
            "X_WC": np.asarray(stream.X_WC).tolist(), "frame_indices": np.asarray(stream.frame_indices).tolist()}


def _segment_json(segment: SkillSegment) -> dict[str, Any]:
    return {"name": segment.name, "start": segment.start, "end": segment.end,
            "entities": list(segment.entities), "anchor": segment.anchor}


def segment_from_json(data: Mapping[str, Any]) -> SkillSegment:
    return SkillSegment(str(data["name"]), int(data["start"]), int(data["end"]), tuple(data["entities"]), str(data["anchor"]))


def save_demo(folder: str | os.PathLike[str], demo: Demonstration, truth: DemoTruth | None = None) -> Path:
    """Write ``demo`` (and ``truth``) as a demonstration folder; files are written under
    temporary names and renamed, ``demo.json`` last, so a folder with ``demo.json`` is whole."""
    from caster_core.depthfile import save_depth
    from caster_core.videofile import write_mp4

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / DEMO_FILE).unlink(missing_ok=True)

    def atomic(name: str, write: Any) -> None:
        tmp = folder / f".{name}.tmp{Path(name).suffix}"
        write(tmp)
        os.replace(tmp, folder / name)

    atomic("signals.npz", lambda p: np.savez_compressed(p, **{n: getattr(demo, n) for n in _SIGNALS}))
    for stream in demo.cameras:
        atomic(f"{stream.name}.mp4", lambda p, s=stream: write_mp4(p, s.rgb, demo.fps / max(1, _stride(s))))
        atomic(f"{stream.name}.depth.npz", lambda p, s=stream: save_depth(p, s.depth, "metric"))
    if truth is not None:
        arrays = {"object_poses": truth.object_poses, **{f"segmentation_{k}": v for k, v in truth.segmentation.items()}}
        atomic("truth.npz", lambda p: np.savez_compressed(p, **arrays))
        meta = {"object_names": list(truth.object_names), "labels_order": list(truth.labels_order),
                "cameras": sorted(truth.segmentation), "segments": [_segment_json(s) for s in truth.segments]}
        atomic("truth.json", lambda p: p.write_text(json.dumps(meta, indent=1)))
    record = {
        "format": DEMO_FORMAT, "domain": demo.domain, "seed": demo.seed, "goal": demo.goal, "fps": demo.fps,
        "num_frames": demo.num_frames, "cameras": [_camera_json(s) for s in demo.cameras],
        "provenance": dict(demo.provenance), "task": demo.task.model_dump(mode="json", exclude_defaults=True),
    }
    atomic(DEMO_FILE, lambda p: p.write_text(json.dumps(record, indent=1)))
    return folder


def _stride(stream: CameraStream) -> int:
    steps = np.diff(stream.frame_indices)
    return int(steps[0]) if steps.size else 1


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise MissingFileError(f"{path}: not found", "a demonstration folder holds demo.json; record one with `caster demos record`")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise BadInputError(f"{path}: not readable JSON ({exc})", "record the demonstration again") from exc
    return data


def load_demo(folder: str | os.PathLike[str]) -> Demonstration:
    """Read a demonstration folder written by :func:`save_demo`."""
    from caster_core.depthfile import load_depth
    from caster_core.videofile import read_video

    folder = Path(folder)
    record = _read_json(folder / DEMO_FILE)
    if record.get("format") != DEMO_FORMAT:
        raise BadInputError(f"{folder}: demonstration format {record.get('format')!r}, this caster reads {DEMO_FORMAT}",
                            "record it again with this version's `caster demos record`")
    try:
        with np.load(folder / "signals.npz") as signals:
            arrays = {name: np.asarray(signals[name]) for name in _SIGNALS}
        cameras = []
        for cam in record["cameras"]:
            rgb, _ = read_video(folder / f"{cam['name']}.mp4")
            depth = load_depth(folder / f"{cam['name']}.depth.npz")
            intrinsics = CameraIntrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
            cameras.append(CameraStream(cam["name"], np.asarray(cam["frame_indices"]), rgb, depth, intrinsics, np.asarray(cam["X_WC"])))
        task = TaskSpec.model_validate(record["task"])
        return Demonstration(domain=record["domain"], seed=int(record["seed"]), goal=record["goal"], task=task,
                             fps=float(record["fps"]), cameras=tuple(cameras), provenance=record.get("provenance", {}), **arrays)
    except (OSError, KeyError, ValueError) as exc:
        if isinstance(exc, BadInputError):
            raise
        raise BadInputError(f"{folder}: not a readable demonstration ({type(exc).__name__}: {exc})",
                            "record it again with `caster demos record`") from exc


def load_truth(folder: str | os.PathLike[str]) -> DemoTruth:
    """Read ``truth.npz`` / ``truth.json`` of a demonstration folder."""
    folder = Path(folder)
    meta = _read_json(folder / "truth.json")
    with np.load(folder / "truth.npz") as arrays:
        segmentation = {camera: np.asarray(arrays[f"segmentation_{camera}"]) for camera in meta["cameras"]}
        poses = np.asarray(arrays["object_poses"])
    return DemoTruth(tuple(meta["object_names"]), poses, segmentation, tuple(meta["labels_order"]),
                     tuple(segment_from_json(s) for s in meta["segments"]))


def demo_folders(root: str | os.PathLike[str]) -> list[Path]:
    """The demonstration folders under ``root`` (``root`` itself when it is one), sorted."""
    root = Path(root)
    if (root / DEMO_FILE).is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob(DEMO_FILE))
    if not found:
        raise MissingFileError(f"{root}: no demonstrations (no demo.json below it)", "record some with `caster demos record DOMAIN --seeds 0-19 --out DIR`")
    return found


__all__ = [
    "CameraStream", "Demonstration", "DemoTruth", "Recording", "SkillSegment", "save_demo", "load_demo", "load_truth",
    "demo_folders", "segment_from_json", "DEMO_FORMAT",
]
