"""The file format of a chosen trajectory, for a robot controller to read (docs/trajectory-format.md).

A trajectory is two files with one stem, plus an optional CSV:

- ``<stem>.npz``: ``times_s`` ``float64 (T,)`` s; ``joint_positions`` ``float64 (T, J)`` rad,
  the commanded arm joint positions in the order of ``joint_names``; ``gripper_commands``
  ``float64 (T,)`` in [0, 1], 1 = closed; ``tcp_poses_W`` ``float64 (T, 7)`` the commanded
  tool-centre-point poses ``X_WT`` = ``[x, y, z, qw, qx, qy, qz]`` (m, unit quaternion) in
  the world frame ``W``.
- ``<stem>.json``: the format name and version, robot, joint names, fps, frame count, frame
  names, the robot base pose ``X_WB``, units, the SHA-256 of the ``.npz`` (so a mismatched
  pair is caught), and provenance.
- ``<stem>.csv`` (optional): one row per frame, the same numbers, with a header row.

Every file is written to a temporary file and renamed into place; the ``.json`` is renamed
last, so a reader never pairs a new ``.npz`` with an old sidecar without noticing.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import IO, TYPE_CHECKING, Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError, MissingFileError
from caster_core.geometry import IDENTITY_POSE, is_valid_pose
from caster_core.pipeline.rundir import atomic_path, file_hash, json_dumps

if TYPE_CHECKING:
    from caster_core.robots import RobotDescription
    from caster_core.trajectory import JointPlan

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RobotTrajectory",
    "trajectory_paths",
    "write_trajectory",
    "write_trajectory_csv",
    "read_trajectory",
    "csv_header",
]

F = NDArray[np.float64]

FORMAT_NAME = "caster-trajectory"
FORMAT_VERSION = 1
"""The version this module writes and the only one it reads."""

ARRAYS = ("times_s", "joint_positions", "gripper_commands", "tcp_poses_W")
UNITS = {
    "times_s": "s",
    "joint_positions": "rad",
    "gripper_commands": "1 (0 = open, 1 = closed)",
    "tcp_poses_W": "[x, y, z] m, [qw, qx, qy, qz] unit quaternion (scalar first)",
}
TIME_TOLERANCE_S = 1e-6
"""How far a frame time may be from ``times_s[0] + i / fps``."""

HINT = "see docs/trajectory-format.md; write the file with caster_core.trajectoryfile.write_trajectory"


def _fail(message: str, hint: str = HINT) -> NoReturn:
    raise BadInputError(message, hint)


def _array(value: ArrayLike, name: str) -> F:
    try:
        out = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"{name} must be numeric: {exc}", HINT) from exc
    if not np.all(np.isfinite(out)):
        _fail(f"{name} must be finite")
    out.setflags(write=False)
    return out


def _json_compatible(value: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    try:
        plain = json.loads(json.dumps(dict(value)))
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"{name} must be JSON-compatible: {exc}", "use str, numbers, bool, None, lists and dicts") from exc
    return MappingProxyType(plain)


@dataclass(frozen=True, eq=False)
class RobotTrajectory:
    """A trajectory a controller can execute open-loop, ``T`` frames at ``fps``.

    ``times_s`` ``(T,)`` s, strictly increasing at ``1 / fps`` steps; ``joint_positions``
    ``(T, J)`` rad, the commanded arm joints in the order of ``joint_names``;
    ``gripper_commands`` ``(T,)`` in [0, 1] (1 = closed); ``tcp_poses_W`` ``(T, 7)`` the
    commanded TCP poses ``X_WT`` in ``W``. ``robot`` names the robot (a scene's ``robot.name``),
    ``base_frame`` and ``tcp_frame`` its URDF frames for the base ``B`` and the TCP ``T``,
    ``base_pose_W`` ``(7,)`` is ``X_WB`` (identity when ``W`` is the base frame, the usual case).
    ``provenance``: JSON-compatible notes (run, seed, candidate index, cost).
    """

    times_s: F
    joint_positions: F
    gripper_commands: F
    tcp_poses_W: F
    joint_names: tuple[str, ...]
    robot: str
    fps: float
    base_frame: str = "base"
    tcp_frame: str = "tcp"
    base_pose_W: F = field(default_factory=lambda: IDENTITY_POSE.copy())
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = _array(self.times_s, "times_s")
        q = _array(self.joint_positions, "joint_positions")
        gripper = _array(self.gripper_commands, "gripper_commands")
        tcp = _array(self.tcp_poses_W, "tcp_poses_W")
        base = _array(self.base_pose_W, "base_pose_W")
        names = tuple(str(n) for n in self.joint_names)
        fps = float(self.fps)
        if times.ndim != 1 or times.size == 0:
            _fail(f"times_s must be (T,) with T >= 1, got shape {times.shape}")
        T = times.shape[0]
        if not (np.isfinite(fps) and fps > 0):
            _fail(f"fps must be > 0, got {self.fps}")
        if times[0] < 0:
            _fail(f"times_s must start at or after 0 s, got {times[0]}")
        if T > 1:
            expected = times[0] + np.arange(T) / fps
            worst = float(np.max(np.abs(times - expected)))
            if worst > TIME_TOLERANCE_S:
                _fail(f"times_s must step by 1/fps = {1 / fps:.6g} s; frame times are off by up to {worst:.3g} s",
                      "resample the trajectory to a uniform clock or set fps to its rate")
        if not names or len(set(names)) != len(names):
            _fail(f"joint_names must be non-empty and unique, got {list(names)}")
        if q.shape != (T, len(names)):
            _fail(f"joint_positions must be (T, J) = ({T}, {len(names)}) for {len(names)} joint names, got {q.shape}")
        if gripper.shape != (T,):
            _fail(f"gripper_commands must be ({T},), got {gripper.shape}")
        if np.any((gripper < 0) | (gripper > 1)):
            _fail(f"gripper_commands must be in [0, 1] (1 = closed), got values in [{gripper.min():g}, {gripper.max():g}]")
        if tcp.shape != (T, 7):
            _fail(f"tcp_poses_W must be ({T}, 7) = [x, y, z, qw, qx, qy, qz], got {tcp.shape}")
        if not is_valid_pose(tcp):
            _fail("tcp_poses_W must hold unit quaternions [qw, qx, qy, qz] in columns 3..6")
        if base.shape != (7,) or not is_valid_pose(base):
            _fail(f"base_pose_W must be one pose (7,) with a unit quaternion, got shape {base.shape}")
        if not self.robot or not self.base_frame or not self.tcp_frame:
            _fail("robot, base_frame and tcp_frame must be non-empty names")
        for name, value in [("times_s", times), ("joint_positions", q), ("gripper_commands", gripper),
                            ("tcp_poses_W", tcp), ("base_pose_W", base), ("joint_names", names), ("fps", fps)]:
            object.__setattr__(self, name, value)
        object.__setattr__(self, "provenance", _json_compatible(self.provenance, "provenance"))

    @property
    def num_frames(self) -> int:
        return int(self.times_s.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame (s)."""
        return float(self.times_s[-1] - self.times_s[0])

    @classmethod
    def from_plan(
        cls,
        plan: JointPlan,
        index: int,
        robot: RobotDescription,
        fps: float,
        base_pose_W: ArrayLike = IDENTITY_POSE,
        provenance: Mapping[str, Any] | None = None,
    ) -> RobotTrajectory:
        """Row ``index`` of a :class:`~caster_core.trajectory.JointPlan` (video clock, frame
        ``t`` at ``t / fps``) for ``robot``."""
        if not 0 <= index < plan.batch_size:
            _fail(f"index {index} is outside the plan's {plan.batch_size} candidates", "pick a row of the plan")
        T = plan.joint_targets.shape[1]
        return cls(
            times_s=np.arange(T) / float(fps), joint_positions=plan.joint_targets[index],
            gripper_commands=plan.gripper_targets[index], tcp_poses_W=plan.tcp_targets[index],
            joint_names=robot.arm_joints, robot=robot.name, fps=fps, base_frame=robot.base_link,
            tcp_frame=robot.tcp_frame, base_pose_W=np.asarray(base_pose_W, dtype=np.float64),
            provenance=dict(provenance or {}),
        )

    def sidecar(self, arrays_sha256: str) -> dict[str, Any]:
        """The ``.json`` sidecar's content for an ``.npz`` with that SHA-256."""
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "num_joints": self.num_joints,
            "num_frames": self.num_frames,
            "fps": self.fps,
            "duration_s": self.duration_s,
            "frame_names": {"world": "W", "base": self.base_frame, "tcp": self.tcp_frame},
            "base_pose_W": [float(c) for c in self.base_pose_W],
            "units": dict(UNITS),
            "arrays": {name: {"shape": list(getattr(self, name).shape), "dtype": "float64"} for name in ARRAYS},
            "arrays_sha256": arrays_sha256,
            "provenance": dict(self.provenance),
        }


def trajectory_paths(path: str | Path) -> tuple[Path, Path, Path]:
    """``(<stem>.npz, <stem>.json, <stem>.csv)`` for ``path``, which may name any of the three
    files or the stem itself (``chosen_0`` -> ``chosen_0.npz`` ...)."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".npz", ".json", ".csv") else path
    return Path(f"{stem}.npz"), Path(f"{stem}.json"), Path(f"{stem}.csv")


def csv_header(trajectory: RobotTrajectory) -> list[str]:
    """The CSV columns: ``time_s``, ``<joint>_rad`` per joint, ``gripper_command``,
    ``tcp_x_m``, ``tcp_y_m``, ``tcp_z_m``, ``tcp_qw``, ``tcp_qx``, ``tcp_qy``, ``tcp_qz``."""
    return ["time_s", *(f"{name}_rad" for name in trajectory.joint_names), "gripper_command",
            "tcp_x_m", "tcp_y_m", "tcp_z_m", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz"]


def _csv_table(trajectory: RobotTrajectory) -> F:
    return np.column_stack([trajectory.times_s, trajectory.joint_positions, trajectory.gripper_commands,
                            trajectory.tcp_poses_W])


def _write_arrays(handle: IO[bytes], arrays: Mapping[str, F]) -> None:
    np.savez_compressed(handle, **arrays)


def _write_csv(handle: IO[str], trajectory: RobotTrajectory) -> None:
    handle.write(",".join(csv_header(trajectory)) + "\n")
    np.savetxt(handle, _csv_table(trajectory), delimiter=",", fmt="%.17g")


def write_trajectory_csv(path: str | Path, trajectory: RobotTrajectory) -> Path:
    """Write only the CSV (one row per frame, header first, full float precision) atomically."""
    csv_path = trajectory_paths(path)[2]
    with atomic_path(csv_path) as tmp, tmp.open("w", encoding="utf-8", newline="") as handle:
        _write_csv(handle, trajectory)
    return csv_path


def write_trajectory(path: str | Path, trajectory: RobotTrajectory, *, csv: bool = False) -> list[Path]:
    """Write ``trajectory`` to ``<stem>.npz`` and ``<stem>.json`` (and ``<stem>.csv`` with
    ``csv=True``) atomically; returns the files. ``path`` names the stem or any of the files.

    Everything is written to temporary files first; only when all succeeded are they renamed
    into place, the ``.json`` last. A failure leaves the previous files (if any) as they were.
    """
    npz_path, json_path, csv_path = trajectory_paths(path)
    arrays = {name: getattr(trajectory, name) for name in ARRAYS}
    with contextlib.ExitStack() as stack:
        # ExitStack renames in reverse order of entry: csv, then npz, then json.
        tmp_json = stack.enter_context(atomic_path(json_path))
        tmp_npz = stack.enter_context(atomic_path(npz_path))
        with tmp_npz.open("wb") as handle:
            _write_arrays(handle, arrays)
        if csv:
            tmp_csv = stack.enter_context(atomic_path(csv_path))
            with tmp_csv.open("w", encoding="utf-8", newline="") as handle:
                _write_csv(handle, trajectory)
        tmp_json.write_text(json_dumps(trajectory.sidecar(file_hash(tmp_npz))), encoding="utf-8")
    return [npz_path, json_path, *([csv_path] if csv else [])]


def read_trajectory(path: str | Path) -> RobotTrajectory:
    """Read a trajectory written by :func:`write_trajectory` (``path`` names the stem or any
    of its files), checking the format version, that the two files belong together, and
    every shape; a :class:`~caster_core.errors.BadInputError` says what is wrong."""
    npz_path, json_path, _ = trajectory_paths(path)
    for file in (json_path, npz_path):
        if not file.is_file():
            raise MissingFileError(f"trajectory file not found: {file}",
                                   "a trajectory is a .npz with its .json sidecar of the same stem")
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(f"cannot read trajectory sidecar {json_path}: {exc}", HINT) from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        _fail(f"{json_path} is not a caster trajectory sidecar (format {meta.get('format') if isinstance(meta, dict) else None!r}, "
              f"expected {FORMAT_NAME!r})")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        _fail(f"{json_path}: trajectory format_version {version!r} is not supported; this caster reads version {FORMAT_VERSION}",
              "read it with the caster version that wrote it, or write it again with this one")
    missing = [k for k in ("robot", "joint_names", "fps", "num_frames", "frame_names", "base_pose_W", "arrays_sha256")
               if k not in meta]
    if missing:
        _fail(f"{json_path} lacks the keys {missing}")
    if file_hash(npz_path) != meta["arrays_sha256"]:
        _fail(f"{npz_path} does not match its sidecar {json_path.name} (SHA-256 differs): the pair is not from one write",
              "write the trajectory again; never copy one of the two files alone")
    try:
        with np.load(npz_path, allow_pickle=False) as data:
            absent = [name for name in ARRAYS if name not in data.files]
            if absent:
                _fail(f"{npz_path} lacks the arrays {absent}")
            arrays = {name: data[name] for name in ARRAYS}
    except (OSError, ValueError) as exc:
        raise BadInputError(f"cannot read trajectory arrays {npz_path}: {exc}", HINT) from exc
    if arrays["times_s"].shape != (meta["num_frames"],):
        _fail(f"{npz_path}: times_s has shape {arrays['times_s'].shape} but the sidecar says {meta['num_frames']} frames")
    frames = meta["frame_names"] if isinstance(meta["frame_names"], dict) else {}
    try:
        return RobotTrajectory(
            **arrays, joint_names=tuple(meta["joint_names"]), robot=str(meta["robot"]), fps=float(meta["fps"]),
            base_frame=str(frames.get("base", "base")), tcp_frame=str(frames.get("tcp", "tcp")),
            base_pose_W=np.asarray(meta["base_pose_W"], dtype=np.float64), provenance=meta.get("provenance") or {},
        )
    except BadInputError as exc:
        raise BadInputError(f"{npz_path}: {exc.message}", exc.hint) from exc
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"{json_path}: malformed sidecar value: {exc}", HINT) from exc

