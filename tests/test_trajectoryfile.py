"""The trajectory file format: round trips, shape and version checks, atomic writes, CSV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import caster_core.trajectoryfile as tf
from caster_core.errors import BadInputError, MissingFileError
from caster_core.pipeline.rundir import file_hash
from caster_core.robots import RobotDescription
from caster_core.trajectory import JointPlan
from caster_core.trajectoryfile import (
    RobotTrajectory,
    csv_header,
    read_trajectory,
    trajectory_paths,
    write_trajectory,
    write_trajectory_csv,
)

JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


def trajectory(T: int = 9, fps: float = 24.0, offset: float = 0.0) -> RobotTrajectory:
    times = np.arange(T) / fps
    q = np.linspace(-1.0, 1.0, T)[:, None] * np.linspace(0.1, 0.7, 7)[None, :] + offset
    tcp = np.zeros((T, 7))
    tcp[:, 0] = 0.4 + 0.01 * np.arange(T)
    tcp[:, 2] = 0.3
    tcp[:, 4] = 1.0  # 180 deg about x: pointing down
    gripper = np.clip((times - 0.1) / 0.1, 0.0, 1.0)
    return RobotTrajectory(
        times_s=times, joint_positions=q, gripper_commands=gripper, tcp_poses_W=tcp, joint_names=JOINTS, robot="panda",
        fps=fps, base_frame="panda_link0", tcp_frame="panda_hand_tcp",
        provenance={"run": "demo", "seed": 3, "candidate": 12, "cost": 0.25},
    )


def test_round_trip_is_exact(tmp_path: Path) -> None:
    original = trajectory()
    files = write_trajectory(tmp_path / "chosen_0", original)
    assert [f.name for f in files] == ["chosen_0.npz", "chosen_0.json"]
    for name in ("chosen_0", "chosen_0.npz", "chosen_0.json"):
        back = read_trajectory(tmp_path / name)
        for array in tf.ARRAYS:
            np.testing.assert_array_equal(getattr(back, array), getattr(original, array))
            assert getattr(back, array).dtype == np.float64 and not getattr(back, array).flags.writeable
        assert back.joint_names == JOINTS and back.robot == "panda" and back.fps == 24.0
        assert (back.base_frame, back.tcp_frame) == ("panda_link0", "panda_hand_tcp")
        np.testing.assert_array_equal(back.base_pose_W, [0, 0, 0, 1, 0, 0, 0])
        assert dict(back.provenance) == {"run": "demo", "seed": 3, "candidate": 12, "cost": 0.25}


def test_sidecar_documents_the_arrays(tmp_path: Path) -> None:
    write_trajectory(tmp_path / "t.npz", trajectory(T=5))
    meta = json.loads((tmp_path / "t.json").read_text())
    assert meta["format"] == "caster-trajectory" and meta["format_version"] == 1
    assert meta["num_frames"] == 5 and meta["num_joints"] == 7 and meta["joint_names"] == list(JOINTS)
    assert meta["frame_names"] == {"world": "W", "base": "panda_link0", "tcp": "panda_hand_tcp"}
    assert meta["units"]["joint_positions"] == "rad" and meta["units"]["times_s"] == "s"
    assert meta["arrays"]["tcp_poses_W"] == {"shape": [5, 7], "dtype": "float64"}
    assert meta["arrays_sha256"] == file_hash(tmp_path / "t.npz")
    assert meta["duration_s"] == pytest.approx(4 / 24)


def test_csv_holds_one_row_per_frame_at_full_precision(tmp_path: Path) -> None:
    original = trajectory()
    files = write_trajectory(tmp_path / "t", original, csv=True)
    assert files[-1].name == "t.csv"
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].split(",") == csv_header(original)
    assert lines[0].startswith("time_s,panda_joint1_rad,") and lines[0].endswith(",gripper_command,tcp_x_m,tcp_y_m,tcp_z_m,tcp_qw,tcp_qx,tcp_qy,tcp_qz")
    table = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    assert table.shape == (original.num_frames, 1 + 7 + 1 + 7)
    np.testing.assert_array_equal(table[:, 0], original.times_s)
    np.testing.assert_array_equal(table[:, 1:8], original.joint_positions)
    np.testing.assert_array_equal(table[:, 8], original.gripper_commands)
    np.testing.assert_array_equal(table[:, 9:], original.tcp_poses_W)
    only = write_trajectory_csv(tmp_path / "other.npz", original)
    assert only == tmp_path / "other.csv" and only.read_text() == (tmp_path / "t.csv").read_text()


@pytest.mark.parametrize("change, words", [
    ({"joint_positions": np.zeros((9, 6))}, "joint_positions must be (T, J) = (9, 7)"),
    ({"gripper_commands": np.zeros(8)}, "gripper_commands must be (9,)"),
    ({"gripper_commands": np.full(9, 1.5)}, "in [0, 1]"),
    ({"tcp_poses_W": np.zeros((9, 7))}, "unit quaternions"),
    ({"tcp_poses_W": np.zeros((9, 6))}, "tcp_poses_W must be (9, 7)"),
    ({"times_s": np.arange(9) / 30.0}, "step by 1/fps"),
    ({"times_s": np.zeros((9, 1))}, "times_s must be (T,)"),
    ({"joint_positions": np.full((9, 7), np.nan)}, "must be finite"),
    ({"joint_names": JOINTS[:6] + ("panda_joint1",)}, "unique"),
    ({"fps": 0.0}, "fps must be > 0"),
    ({"provenance": {"bad": object()}}, "JSON-compatible"),
])
def test_bad_shapes_and_values_are_rejected(change: dict, words: str) -> None:
    good = trajectory()
    fields = {name: getattr(good, name) for name in ("times_s", "joint_positions", "gripper_commands", "tcp_poses_W",
                                                     "joint_names", "robot", "fps", "provenance")}
    with pytest.raises(BadInputError) as info:
        RobotTrajectory(**{**fields, **change})
    assert words in info.value.message and info.value.hint


def _rewrite_arrays(stem: Path, **arrays: np.ndarray) -> None:
    """Replace arrays in a written trajectory and keep the sidecar's hash in step, as a
    careless tool would."""
    npz, meta_path = trajectory_paths(stem)[:2]
    with np.load(npz) as data:
        content = {k: data[k] for k in data.files}
    content.update(arrays)
    np.savez(npz, **content)
    meta = json.loads(meta_path.read_text())
    meta["arrays_sha256"] = file_hash(npz)
    meta_path.write_text(json.dumps(meta))


def test_bad_shapes_in_a_file_are_reported_with_the_file(tmp_path: Path) -> None:
    write_trajectory(tmp_path / "t", trajectory())
    _rewrite_arrays(tmp_path / "t", joint_positions=np.zeros((9, 3)))
    with pytest.raises(BadInputError) as info:
        read_trajectory(tmp_path / "t")
    assert "t.npz" in info.value.message and "joint_positions must be (T, J)" in info.value.message
    _rewrite_arrays(tmp_path / "t", joint_positions=trajectory().joint_positions, times_s=np.arange(4) / 24.0)
    with pytest.raises(BadInputError, match="the sidecar says 9 frames"):
        read_trajectory(tmp_path / "t")


def test_missing_array_is_reported(tmp_path: Path) -> None:
    write_trajectory(tmp_path / "t", trajectory())
    npz, meta_path = trajectory_paths(tmp_path / "t")[:2]
    with np.load(npz) as data:
        content = {k: data[k] for k in data.files if k != "gripper_commands"}
    np.savez(npz, **content)
    meta = json.loads(meta_path.read_text())
    meta["arrays_sha256"] = file_hash(npz)
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(BadInputError, match="lacks the arrays \\['gripper_commands'\\]"):
        read_trajectory(tmp_path / "t")


@pytest.mark.parametrize("key, value, words", [
    ("format_version", 2, "format_version 2 is not supported; this caster reads version 1"),
    ("format_version", None, "format_version None"),
    ("format", "something-else", "is not a caster trajectory sidecar"),
])
def test_wrong_format_or_version_is_rejected(tmp_path: Path, key: str, value: object, words: str) -> None:
    write_trajectory(tmp_path / "t", trajectory())
    meta_path = tmp_path / "t.json"
    meta = json.loads(meta_path.read_text())
    meta[key] = value
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(BadInputError) as info:
        read_trajectory(tmp_path / "t")
    assert words in info.value.message and info.value.hint


def test_mismatched_pair_and_missing_files_are_rejected(tmp_path: Path) -> None:
    write_trajectory(tmp_path / "a", trajectory())
    write_trajectory(tmp_path / "b", trajectory(offset=0.1))
    (tmp_path / "b.npz").replace(tmp_path / "a.npz")
    with pytest.raises(BadInputError, match="does not match its sidecar"):
        read_trajectory(tmp_path / "a")
    with pytest.raises(MissingFileError):
        read_trajectory(tmp_path / "b")  # its .npz is gone
    with pytest.raises(MissingFileError):
        read_trajectory(tmp_path / "nothing.npz")
    (tmp_path / "c.json").write_text("{not json")
    (tmp_path / "c.npz").write_bytes(b"")
    with pytest.raises(BadInputError, match="cannot read trajectory sidecar"):
        read_trajectory(tmp_path / "c")


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(handle, arrays) -> None:
        handle.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(tf, "_write_arrays", broken)
    with pytest.raises(OSError, match="disk full"):
        write_trajectory(tmp_path / "t", trajectory(), csv=True)
    assert _listing(tmp_path) == []


def test_failed_write_keeps_the_previous_trajectory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    old = trajectory()
    write_trajectory(tmp_path / "t", old, csv=True)
    before = {name: (tmp_path / name).read_bytes() for name in _listing(tmp_path)}

    def broken_csv(handle, trajectory) -> None:
        handle.write("time_s,")
        raise RuntimeError("interrupted")

    monkeypatch.setattr(tf, "_write_csv", broken_csv)
    with pytest.raises(RuntimeError, match="interrupted"):
        write_trajectory(tmp_path / "t", trajectory(offset=0.3), csv=True)
    assert {name: (tmp_path / name).read_bytes() for name in _listing(tmp_path)} == before
    np.testing.assert_array_equal(read_trajectory(tmp_path / "t").joint_positions, old.joint_positions)


def test_from_plan_takes_one_row_of_a_joint_plan() -> None:
    B, T, J = 2, 6, 7
    tcp = np.zeros((B, T, 7))
    tcp[..., 3] = 1.0
    tcp[1, :, 0] = 0.5
    plan = JointPlan(joint_targets=np.arange(B * T * J, dtype=float).reshape(B, T, J) * 1e-3,
                     gripper_targets=np.tile(np.linspace(0, 1, T), (B, 1)), tcp_targets=tcp,
                     ik_success=np.ones(B, bool), ik_error_m=np.zeros(B), ik_error_rad=np.zeros(B))
    robot = RobotDescription(name="panda", urdf_path=Path("panda.urdf"), package_dir=Path("."), base_link="panda_link0",
                             tcp_frame="panda_hand_tcp", arm_joints=JOINTS, finger_joints=("f1", "f2"),
                             finger_open_m=0.04, home_q=(0.0,) * 7)
    chosen = RobotTrajectory.from_plan(plan, 1, robot, fps=24.0, provenance={"candidate": 1})
    np.testing.assert_array_equal(chosen.joint_positions, plan.joint_targets[1])
    np.testing.assert_array_equal(chosen.tcp_poses_W, tcp[1])
    np.testing.assert_allclose(chosen.times_s, np.arange(T) / 24.0)
    assert chosen.tcp_frame == "panda_hand_tcp" and chosen.duration_s == pytest.approx(5 / 24)
    with pytest.raises(BadInputError):
        RobotTrajectory.from_plan(plan, 2, robot, fps=24.0)


DOC = Path(__file__).resolve().parents[1] / "docs" / "trajectory-format.md"


def test_the_pages_numpy_example_reads_a_written_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = DOC.read_text(encoding="utf-8")
    block = text.split("Without caster, with numpy alone:", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    write_trajectory(tmp_path / "chosen_0", trajectory())
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, str(DOC), "exec"), scope)
    assert scope["q"].shape == (9, 7) and scope["X_WT"].shape == (9, 7)
    assert scope["meta"]["joint_names"] == list(JOINTS)


def test_the_page_lists_every_array_and_sidecar_key(tmp_path: Path) -> None:
    text = DOC.read_text(encoding="utf-8")
    write_trajectory(tmp_path / "t", trajectory())
    meta = json.loads((tmp_path / "t.json").read_text())
    for key in [*tf.ARRAYS, *meta]:
        assert f"| `{key}` |" in text, key
