import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, quat_angle, quat_from_rotvec
from caster_core.kinematics import RobotKinematics
from caster_core.seeding import MOVE_THRESHOLD_M, detect_motion, seed_from_track
from caster_core.testing.fixtures import tiny_task
from caster_core.trajectory import TrajectoryParameterization
from caster_core.types import ObjectTrack

FPS = 24.0
T = 121
START = np.array([0.45, -0.10, 0.025])  # the tiny scene's block
END = np.array([0.50, 0.15, 0.065])  # resting on the tiny scene's bowl


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load("panda")


@pytest.fixture(scope="module")
def param() -> TrajectoryParameterization:
    table = tiny_task().scene.table
    return TrajectoryParameterization.over_table(16, table_center_xy=table.center, table_size_xy=table.size,
                                                 table_height_m=table.height)


def track_of(positions, visibility=None, confidence=None):
    n = positions.shape[0]
    poses = np.concatenate([positions, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))], axis=1)
    return ObjectTrack(poses, np.ones(n, bool) if visibility is None else visibility,
                       np.ones(n) if confidence is None else confidence)


def block_track(t0=1.5, t1=3.5, noise=0.0, seed=0, lift_m=0.12, end=END):
    """The block lifted from the table to ``end`` (on the bowl) between t0 and t1 (smoothstep)."""
    t = np.arange(T) / FPS
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    p = START + s[:, None] * (np.asarray(end) - START)
    p[:, 2] += 4 * lift_m * s * (1 - s)
    p += np.random.default_rng(seed).normal(0.0, noise, p.shape)
    return track_of(p)


def test_onset_and_stop_of_a_hand_made_track_despite_noise_spikes_and_gaps():
    n = 100
    p = np.zeros((n, 3))
    p[30:71, 2] = np.linspace(0.0, 0.2, 41)  # still until frame 30, 5 mm per frame up to frame 70
    p[71:, 2] = 0.2
    p += np.random.default_rng(1).normal(0.0, 0.0015, p.shape)
    p[10] += [0.0, 0.05, 0.0]  # a one-frame tracker spike
    visibility = np.ones(n, bool)
    visibility[50:56] = False  # lost for six frames mid-motion
    confidence = np.ones(n)
    confidence[80:84] = 0.1  # unsure for four frames at the end
    motion = detect_motion(track_of(p, visibility, confidence), fps=10.0)
    assert 28 <= motion.onset <= 31
    assert 68 <= motion.stop <= 72  # the motion ends at frame 70
    assert motion.onset_s == pytest.approx(motion.onset / 10.0)
    assert not motion.still_moving_at_end
    assert motion.travel_m == pytest.approx(0.2, abs=0.005)
    assert motion.visible_fraction == pytest.approx(0.9)


def test_motion_still_going_at_the_end_is_flagged():
    p = np.zeros((60, 3))
    p[20:, 0] = np.linspace(0.0, 0.2, 40)
    motion = detect_motion(track_of(p), fps=24.0)
    assert motion.still_moving_at_end and motion.stop == 59
    assert 18 <= motion.onset <= 20


def test_a_motion_that_starts_while_the_object_is_hidden_is_dated_from_the_speed_after():
    n = 100
    t = np.arange(n, dtype=float)
    p = np.zeros((n, 3))
    p[:, 2] = np.where(t >= 40, 0.5 * 0.0005 * (t - 40) ** 2, 0.0)  # even acceleration from rest at frame 40
    p[80:, 2] = p[79, 2]
    visibility = np.ones(n, bool)
    visibility[20:56] = False  # a hand covers the object from frame 20 to 55
    motion = detect_motion(track_of(p, visibility), fps=24.0)
    assert 38 <= motion.onset <= 44  # filled linearly, the gap would start the motion at frame 20


def test_rotation_noise_at_rest_does_not_start_the_motion():
    n = 80
    rng = np.random.default_rng(3)
    p = np.zeros((n, 3))
    p[40:60, 0] = np.linspace(0.0, 0.2, 20)
    p[60:, 0] = 0.2
    p += rng.normal(0.0, 0.004, p.shape)  # a monocular tracker's noise: 4 mm and 0.2 rad
    q = quat_from_rotvec(rng.normal(0.0, 0.2 / math.sqrt(3), (n, 3)))
    track = ObjectTrack(np.concatenate([p, q], axis=1), np.ones(n, bool), np.ones(n))
    motion = detect_motion(track, fps=24.0)
    assert 36 <= motion.onset <= 41
    assert 58 <= motion.stop <= 63


def test_a_track_lost_in_the_air_stops_where_it_was_last_seen(kin, param):
    track = block_track()
    confidence = np.ones(T)
    confidence[70:] = 0.0  # lost at 2.9 s, while the block is carried above the bowl
    lost = ObjectTrack(track.poses_W, track.visibility, confidence)
    motion = detect_motion(lost, FPS)
    assert motion.lost_at_end and not motion.still_moving_at_end
    assert motion.stop == 69
    seed = seed_from_track(lost, tiny_task().scene, "block", param, kin)
    assert seed.diagnostics.release_gap_m > 0.03
    assert math.isfinite(seed.release_time_s)  # let go where it was last seen
    assert seed.release_time_s == pytest.approx(69 / FPS + 0.1)


def test_a_track_that_never_moves_or_is_never_seen_is_refused():
    still = np.zeros((50, 3)) + np.random.default_rng(0).normal(0.0, 0.001, (50, 3))
    still[25] += 0.03  # one spike is not a motion
    with pytest.raises(BadInputError, match="never moves"):
        detect_motion(track_of(still), fps=24.0)
    moving = np.linspace([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], 50)
    with pytest.raises(BadInputError, match="never visible"):
        detect_motion(track_of(moving, visibility=np.zeros(50, bool)), fps=24.0)
    with pytest.raises(BadInputError, match="never visible"):
        detect_motion(track_of(moving, confidence=np.full(50, 0.1)), fps=24.0)
    assert MOVE_THRESHOLD_M == 0.02


def test_seed_from_the_block_track_grasps_then_carries(kin, param):
    task = tiny_task()
    track = block_track(noise=0.002)
    seed = seed_from_track(track, task.scene, "block", param, kin)
    assert seed.vector.shape == (param.dimension,)
    assert param.bounds.contains(seed.vector)
    assert seed.tcp_path.shape == (T, 7)
    assert 1.4 <= seed.motion.onset_s <= 1.6 and 3.3 <= seed.motion.stop_s <= 3.6
    # The gripper closes before the carry (closing ramp + settle) and opens after it.
    assert seed.grasp_time_s <= seed.motion.onset_s + seed.diagnostics.time_shift_s - param.gripper_ramp_s
    assert seed.release_time_s > seed.motion.stop_s
    (_, schedule), = param.decode(seed.vector)
    assert schedule.close_s == pytest.approx(seed.grasp_time_s)
    assert schedule.open_s == pytest.approx(seed.release_time_s)
    # At the grasp the path is at the block's scene pose through the grasp, top-down.
    i = int(np.ceil(seed.grasp_time_s * FPS))
    grasp_pose = compose_poses(np.array([*START, 1.0, 0.0, 0.0, 0.0]), seed.grasp.X_OT)
    np.testing.assert_allclose(seed.tcp_path[i, :3], grasp_pose[:3], atol=1e-9)
    # Starts at the home TCP, ends retreated above the bowl.
    home = kin.tcp_pose(kin.home)
    np.testing.assert_allclose(seed.tcp_path[0, :3], home[:3], atol=1e-9)
    assert seed.tcp_path[-1, 2] == pytest.approx(END[2] + seed.grasp.X_OT[2] + 0.10, abs=0.01)
    d = seed.diagnostics
    assert d.ik_success and d.clip_change == 0.0
    assert d.grasp_fit_error_m < 0.005 and d.fit_error_m < 0.03  # measured 3.8 mm and 24 mm with P = 16
    assert d.anchor_offset_m < 0.003
    assert seed.plan.joint_targets.shape == (1, T, 7)
    again = seed_from_track(track, task.scene, "block", param, kin)
    np.testing.assert_array_equal(again.vector, seed.vector)


def test_an_early_motion_shifts_the_carry_and_a_late_one_is_refused(kin, param):
    task = tiny_task()
    early = seed_from_track(block_track(t0=0.2, t1=2.0), task.scene, "block", param, kin)
    assert early.diagnostics.time_shift_s > 0.8
    assert early.grasp_time_s >= 0.8 + 0.5 - 1e-9  # approach (>= 0.8 s) and descent (0.5 s) first
    assert early.diagnostics.carry_scale == pytest.approx(0.6)  # catching up as fast as allowed
    on_time = seed_from_track(block_track(t0=1.8, t1=3.5), task.scene, "block", param, kin)
    assert on_time.diagnostics.time_shift_s == 0.0 and on_time.diagnostics.carry_scale == pytest.approx(1.0)
    squeezed = seed_from_track(block_track(t0=0.2, t1=4.8), task.scene, "block", param, kin)
    assert squeezed.diagnostics.carry_scale < 1.0
    assert squeezed.release_time_s <= param.duration_s
    with pytest.raises(BadInputError, match="no time"):
        seed_from_track(block_track(t0=4.1, t1=4.7), task.scene, "block", param, kin)


def test_a_track_still_moving_at_the_end_keeps_the_gripper_closed(kin, param):
    seed = seed_from_track(block_track(t0=2.0, t1=6.0), tiny_task().scene, "block", param, kin)
    assert seed.motion.still_moving_at_end
    assert math.isinf(seed.release_time_s)
    assert seed.vector[-1] == pytest.approx(param.open_bounds_s[1])  # "never" encodes as the upper bound


def test_a_turning_object_turns_the_tcp_with_it(kin, param):
    base = block_track()
    t = np.arange(T) / FPS
    s = np.clip((t - 1.5) / 2.0, 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    quats = quat_from_rotvec(np.stack([np.zeros(T), np.zeros(T), 1.0 * s], axis=1))  # a 1 rad turn about z
    track = ObjectTrack(np.concatenate([base.poses_W[:, :3], quats], axis=1), base.visibility, base.confidence)
    seed = seed_from_track(track, tiny_task().scene, "block", param, kin)
    assert seed.diagnostics.ik_success and seed.diagnostics.clip_change == 0.0
    i_grasp = int(np.ceil(seed.grasp_time_s * FPS))
    i_release = int(np.floor(seed.release_time_s * FPS))
    turned = quat_angle(seed.tcp_path[i_grasp, 3:], seed.tcp_path[i_release, 3:])
    assert turned == pytest.approx(1.0, abs=0.02)
    fitted = param.tcp_paths(seed.vector[None])[0]
    assert quat_angle(fitted[i_release, 3:], seed.tcp_path[i_release, 3:]) < 0.02


def test_an_object_held_still_in_the_air_is_not_let_go(kin, param):
    task = tiny_task()
    placed = seed_from_track(block_track(), task.scene, "block", param, kin)
    assert abs(placed.diagnostics.release_gap_m) < 0.002  # resting on the bowl's top
    held = seed_from_track(block_track(end=(0.30, 0.05, 0.2), lift_m=0.0), task.scene, "block", param, kin)
    assert not held.motion.still_moving_at_end
    assert held.diagnostics.release_gap_m == pytest.approx(0.175, abs=0.005)  # its bottom above the table, at the stop
    assert math.isinf(held.release_time_s)


def test_seed_inputs_are_checked(kin, param):
    task = tiny_task()
    short = track_of(np.zeros((50, 3)))
    with pytest.raises(BadInputError, match="frames"):
        seed_from_track(short, task.scene, "block", param, kin)
    with pytest.raises(BadInputError, match="no object named"):
        seed_from_track(block_track(), task.scene, "banana", param, kin)
