"""A rerun recording (``.rrd``) of a finished run directory, for the rerun viewer.

Everything but the twin rollouts is read from the run directory's files
(:mod:`caster_core.pipeline.artifacts`, :mod:`caster_core.trajectoryfile`), so a resumed run
records what a fresh one does. The rollouts are recomputed: each executed run's best execution
(a success first, then the lowest cost, as for ``best_rollout.mp4``) is replayed by a fresh
simulator in its evaluation world, rebuilt from the perturbation its record holds.

Entity paths (docs/rerun.md); a pose is a ``Transform3D`` of ``X_WE``, the entity ``E`` in the
world frame ``W`` (metres, z up), with static ``TransformAxes3D`` of 5 cm::

    world/camera                        X_WC and pinhole of observation.npz (OpenCV axes), static
    world/camera/rgb, world/camera/depth  its picture and depth (mm units; 0 unknown), static
    world/twin/run_<r>/<object>         object poses of run r's replayed best execution
    world/twin/run_<r>/robot/tcp        the tool-centre point the twin reports
    world/twin/run_<r>/robot/<joint>    each arm joint's frame (forward kinematics of the twin's joints)
    world/tracks/video_<seed>/<object>  the tracker's object poses in video <seed>
    reference/<feature>, reference/weight   the feature reference, one scalar series per column
    reference/run_<r>/...               a single_video extractor's reference of run r
    images/twin/run_<r>                 best_rollout.mp4's frames (JPEG); r the run it shows

``r`` and ``seed`` are three digits (``run_000``, ``video_000``). Timelines: ``time`` (a
duration, s) and ``frame`` (an index) on the video clock: frame ``i`` at ``i / fps``. The twin
reports each frame's state at its end; it is put at the time of the reference and track frames
of the same index, which the optimizer compares it with.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, CasterError
from caster_core.pipeline.rundir import atomic_path, read_json

if TYPE_CHECKING:
    from caster_core.protocols import Simulator
    from caster_core.specs import TaskSpec
    from caster_core.trajectoryfile import RobotTrajectory
    from caster_core.types import RolloutBatch

__all__ = ["INSTALL_HINT", "SUFFIX", "best_executions", "check_recording_path", "replay_execution", "require_rerun",
           "write_recording"]

SUFFIX = ".rrd"
INSTALL_HINT = "pip install 'caster-core[rerun]'"
AXIS_LENGTH_M = 0.05
JPEG_QUALITY = 85
F = NDArray[np.float64]


def check_recording_path(path: Path) -> Path:
    """``path`` if a recording can be written there: suffix ``.rrd``, an existing parent folder,
    not a folder itself; else :class:`BadInputError`."""
    if path.suffix != SUFFIX:
        raise BadInputError(f"--rerun {path}: a rerun recording ends in {SUFFIX}", f"name the file like run{SUFFIX}")
    if not path.parent.is_dir():
        raise BadInputError(f"--rerun {path}: folder {path.parent} does not exist", "create it first or choose another path")
    if path.is_dir():
        raise BadInputError(f"--rerun {path} is a folder", f"name a file ending in {SUFFIX}")
    return path


def require_rerun() -> None:
    """Raise :class:`BadInputError` with the install hint when rerun-sdk cannot be imported."""
    try:
        import rerun  # noqa: F401
    except ImportError as exc:
        raise BadInputError(f"--rerun needs rerun-sdk, which cannot be imported ({exc})", INSTALL_HINT) from exc


def write_recording(run_dir: Path, path: Path, new_simulator: Callable[[], Simulator] | None = None) -> dict[str, int]:
    """Write the recording of ``run_dir`` to ``path`` (a temporary file renamed into place, so an
    existing file is replaced whole or not at all). ``new_simulator`` builds the twin for the
    replays (None: no ``world/twin``). Returns entity path -> frames logged (0: static)."""
    require_rerun()
    import rerun as rr

    from caster_core.tasks import load_task_file
    from caster_core.yamlio import load_yaml

    task = load_task_file(run_dir / "task.yaml")
    spec = load_yaml(run_dir / "spec.yaml") or {}
    fps = float((spec.get("clock") or {}).get("fps") or task.clock.fps)
    recording = rr.RecordingStream("caster")
    recording.set_log_time_enabled(False)
    recording.set_log_tick_enabled(False)
    entities: dict[str, int] = {}
    with atomic_path(path) as tmp:
        recording.save(tmp)
        try:
            recording.send_recording_name(f"{spec.get('name', run_dir.name)} ({run_dir.name})")
            log = _Logger(recording, fps, entities)
            _log_observation(log, run_dir)
            _log_tracks(log, run_dir)
            _log_references(log, run_dir)
            if new_simulator is not None:
                for run, stem in best_executions(run_dir / "optimizer").items():
                    _log_replay(log, task, run, stem, new_simulator)
            _log_rollout_video(log, run_dir / "optimizer")
            recording.flush()
        finally:
            recording.disconnect()  # closes the file sink: its footer is written before the rename
    return entities


class _Logger:
    """Logs whole time series at once (``send_columns``) on the ``time`` and ``frame`` timelines."""

    def __init__(self, recording: Any, fps: float, entities: dict[str, int]) -> None:
        self.recording, self.fps, self.entities = recording, fps, entities

    def _indexes(self, T: int) -> list[Any]:
        import rerun as rr

        frames = np.arange(T)
        return [rr.TimeColumn("time", duration=frames / self.fps), rr.TimeColumn("frame", sequence=frames)]

    def columns(self, entity: str, T: int, columns: Any) -> None:
        """``T`` frames of ``columns`` (a rerun ``ComponentColumnList``) from frame 0."""
        self.recording.send_columns(entity, indexes=self._indexes(T), columns=columns)
        self.entities[entity] = T

    def poses(self, entity: str, X_WE: F) -> None:
        """Poses ``(T, 4, 4)`` of ``entity`` in ``W``, with static axes."""
        import rerun as rr

        self.columns(entity, len(X_WE), rr.Transform3D.columns(translation=X_WE[:, :3, 3], mat3x3=X_WE[:, :3, :3]))
        self.recording.log(entity, rr.TransformAxes3D(AXIS_LENGTH_M), static=True)

    def scalars(self, entity: str, values: F) -> None:
        import rerun as rr

        values = np.asarray(values, dtype=np.float64)
        self.columns(entity, len(values), rr.Scalars.columns(scalars=values))

    def static(self, entity: str, *archetypes: Any) -> None:
        for archetype in archetypes:
            self.recording.log(entity, archetype, static=True)
        self.entities.setdefault(entity, 0)


def _part(name: str) -> str:
    import rerun as rr

    return rr.escape_entity_path_part(name)


def _matrices(poses: F) -> F:
    from caster_core.geometry import pose_to_matrix

    return pose_to_matrix(np.asarray(poses, dtype=np.float64))


def _log_observation(log: _Logger, run_dir: Path) -> None:
    import rerun as rr

    from caster_core.pipeline.artifacts import load_observation

    if not (run_dir / "observation.npz").is_file():
        return
    observation = load_observation(run_dir / "observation.npz")
    X_WC = np.asarray(observation.X_WC, dtype=np.float64)
    intrinsics = observation.intrinsics
    log.static("world/camera", rr.Transform3D(translation=X_WC[:3, 3], mat3x3=X_WC[:3, :3]),
               rr.Pinhole(image_from_camera=intrinsics.K, resolution=[intrinsics.width, intrinsics.height],
                          camera_xyz=rr.ViewCoordinates.RDF))
    log.static("world/camera/rgb", _jpeg(observation.rgb))
    depth_mm = np.round(np.clip(observation.depth, 0.0, 65.535) * 1000.0).astype(np.uint16)
    log.static("world/camera/depth", rr.DepthImage(depth_mm, meter=1000.0))


def _log_tracks(log: _Logger, run_dir: Path) -> None:
    from caster_core.pipeline.artifacts import load_tracks

    folder = run_dir / "tracker"
    for npz in sorted(folder.glob("seed_*.npz")) if folder.is_dir() else []:
        seed = int(npz.stem.split("_")[1])
        for name, track in load_tracks(folder, npz.stem).items():
            log.poses(f"world/tracks/video_{seed:03d}/{_part(name)}", _matrices(track.poses_W))


def _feature_names(metadata: Mapping[str, Any], k: int) -> list[str]:
    """The extractor's column names (``columns`` or ``layout`` in its metadata), else ``feature_<j>``."""
    for key in ("columns", "layout"):
        names = metadata.get(key)
        if isinstance(names, list) and len(names) == k and len(set(map(str, names))) == k:
            return [str(n) for n in names]
    return [f"feature_{j}" for j in range(k)]


def _log_reference(log: _Logger, folder: Path, stem: str, prefix: str) -> None:
    from caster_core.pipeline.artifacts import load_reference

    reference = load_reference(folder, stem)
    for name, column in zip(_feature_names(reference.metadata, reference.reference.shape[1]), reference.reference.T):
        log.scalars(f"{prefix}/{_part(name)}", column)
    log.scalars(f"{prefix}/weight", reference.weights)


def _log_references(log: _Logger, run_dir: Path) -> None:
    if (run_dir / "feature_extractor" / "reference.npz").is_file():
        _log_reference(log, run_dir / "feature_extractor", "reference", "reference")
    folder = run_dir / "optimizer"
    for npz in sorted(folder.glob("run_*.reference.npz")) if folder.is_dir() else []:
        stem = npz.name.removesuffix(".npz")
        _log_reference(log, folder, stem, f"reference/{stem.removesuffix('.reference')}")


def best_executions(folder: Path) -> dict[int, Path]:
    """Run -> the stem of its best execution's trajectory (:func:`~caster_core.pipeline.transfer.execution_rank`)."""
    from caster_core.pipeline.transfer import execution_rank

    best: dict[int, Path] = {}
    for path in sorted(folder.glob("run_[0-9][0-9][0-9].json")) if folder.is_dir() else []:
        record = read_json(path)
        if record.get("status") != "executed" or not record.get("executions"):
            continue
        chosen = min(record["executions"], key=execution_rank)
        best[int(record["run"])] = folder / f"{path.stem}_exec_{chosen['execution']}"
    return best


def replay_execution(task: TaskSpec, stem: Path, new_simulator: Callable[[], Simulator]) -> tuple[RobotTrajectory, RolloutBatch]:
    """The trajectory ``<stem>.npz/.json`` (``<run>_exec_<e>``) and its rollout in that
    execution's evaluation world of ``task`` (the run directory's ``task.yaml``)."""
    from caster_core.evaluation import WorldPerturbation, apply_perturbation
    from caster_core.pipeline.transfer import execute_in_world
    from caster_core.trajectoryfile import read_trajectory

    trajectory = read_trajectory(stem)
    execution = int(stem.name.rsplit("_", 1)[1])
    run = stem.name.rsplit("_exec_", 1)[0]
    record = next(x for x in read_json(stem.parent / f"{run}.json")["executions"] if x["execution"] == execution)
    world = apply_perturbation(task.scene, WorldPerturbation.from_dict(record["world"]))
    rollout = execute_in_world(new_simulator, world, trajectory.joint_positions[None],
                               trajectory.gripper_commands[None], trajectory.fps)
    return trajectory, rollout


def _log_replay(log: _Logger, task: TaskSpec, run: int, stem: Path, new_simulator: Callable[[], Simulator]) -> None:
    from caster_core.kinematics import RobotKinematics

    trajectory, rollout = replay_execution(task, stem, new_simulator)
    if bool(rollout.unstable[0]):
        return  # diverged physics: no meaningful poses
    root = f"world/twin/run_{run:03d}"
    for j, name in enumerate(rollout.object_names):
        log.poses(f"{root}/{_part(name)}", _matrices(rollout.object_poses[0, :, j]))
    log.poses(f"{root}/robot/tcp", _matrices(rollout.ee_poses[0]))
    kinematics = RobotKinematics.load(trajectory.robot)
    q = rollout.joint_positions[0]
    if q.shape[1] == kinematics.num_joints:
        X_WJ = _matrices(trajectory.base_pose_W) @ kinematics.joint_frames(q)  # (T, J, 4, 4)
        for j, name in enumerate(kinematics.joint_names):
            log.poses(f"{root}/robot/{_part(name)}", X_WJ[:, j])


def _jpeg(rgb: NDArray[np.uint8]) -> Any:
    import cv2
    import rerun as rr

    return rr.EncodedImage(contents=_jpeg_bytes(rgb, cv2), media_type="image/jpeg")


def _jpeg_bytes(rgb: NDArray[np.uint8], cv2: Any) -> bytes:
    ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise CasterError("cannot encode a frame as JPEG for the rerun recording")
    return encoded.tobytes()


def _log_rollout_video(log: _Logger, folder: Path) -> None:
    import cv2
    import rerun as rr

    from caster_core.videofile import read_video

    meta, mp4 = folder / "best_rollout.json", folder / "best_rollout.mp4"
    if not (meta.is_file() and mp4.is_file()):
        return
    frames, _ = read_video(mp4)
    run = int(read_json(meta)["provenance"]["run"])
    blobs = [_jpeg_bytes(frame, cv2) for frame in frames]
    log.columns(f"images/twin/run_{run:03d}", len(blobs),
                rr.EncodedImage.columns(blob=blobs, media_type=["image/jpeg"] * len(blobs)))
