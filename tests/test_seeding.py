import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, matrix_to_pose, pose_to_matrix, quat_angle, quat_from_rotvec
from caster_core.kinematics import RobotKinematics
from caster_core.seeding import HIDDEN_CARRY_CLEARANCE_M, MOVE_THRESHOLD_M, detect_motion, seed_from_tracks
from caster_core.specs import ClockSpec, TaskSpec
from caster_core.testing.fixtures import tiny_task
from caster_core.types import ObjectTrack

FPS = 24.0
T = 121
START = np.array([0.45, -0.10, 0.025])  # the tiny scene's block
END = np.array([0.50, 0.15, 0.065])  # resting on the tiny scene's bowl


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load("panda")


CLOCK = ClockSpec(num_frames=T, fps=FPS)


def seed_block(track, scene=None, **options):
    return seed_from_tracks({"block": track}, scene or tiny_task().scene, ["block"], CLOCK, RobotKinematics.load("panda"),
                            **options)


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


def test_a_track_lost_in_the_air_stops_where_it_was_last_seen():
    track = block_track()
    confidence = np.ones(T)
    confidence[70:] = 0.0  # lost at 2.9 s, while the block is carried above the bowl
    lost = ObjectTrack(track.poses_W, track.visibility, confidence)
    motion = detect_motion(lost, FPS)
    assert motion.lost_at_end and not motion.still_moving_at_end
    assert motion.stop == 69
    seed = seed_block(lost)
    assert seed.segments[0].release_gap_m > 0.03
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


def test_a_tracker_that_jumps_away_for_a_few_frames_is_not_followed():
    clean = block_track()
    jumped = clean.poses_W.copy()
    jumped[100:108, :3] += [0.15, 0.0, 0.15]  # latched onto the hand for 8 frames after the block came to rest
    track = ObjectTrack(jumped, clean.visibility, np.full(T, 0.5))
    assert detect_motion(track, FPS).stop == detect_motion(clean, FPS).stop
    seed = seed_block(track)
    assert np.max(np.linalg.norm(seed.tcp_path[:, :3] - seed_block(clean).tcp_path[:, :3], axis=1)) < 0.01


def test_seed_from_the_block_track_grasps_then_carries(kin):
    track = block_track(noise=0.002)
    seed = seed_block(track)
    assert seed.tcp_path.shape == (T, 7) and seed.times_s.shape == (T,)
    (segment,) = seed.segments
    assert segment.object == "block" and segment.kind == "carry" and segment.grasp is not None
    assert 1.4 <= segment.motion.onset_s <= 1.6 and 3.3 <= segment.motion.stop_s <= 3.6
    # The gripper closes before the carry (closing ramp + settle) and opens after it.
    (schedule,) = seed.grasps
    assert schedule.close_s == seed.grasp_time_s == segment.close_s
    assert seed.grasp_time_s <= segment.contact_s - schedule.ramp_s
    assert seed.release_time_s > segment.motion.stop_s
    command = seed.gripper_command()
    assert command[0] == 0.0 and command[int(np.ceil((seed.grasp_time_s + schedule.ramp_s) * FPS))] == 1.0
    assert command[-1] == 0.0
    # At the grasp the path is at the block's scene pose through the grasp, top-down.
    i = int(np.ceil(seed.grasp_time_s * FPS))
    grasp_pose = compose_poses(np.array([*START, 1.0, 0.0, 0.0, 0.0]), segment.X_OT)
    np.testing.assert_allclose(seed.tcp_path[i, :3], grasp_pose[:3], atol=1e-9)
    # Starts at the home TCP, ends retreated above the bowl.
    home = kin.tcp_pose(kin.home)
    np.testing.assert_allclose(seed.tcp_path[0, :3], home[:3], atol=1e-9)
    assert seed.tcp_path[-1, 2] == pytest.approx(END[2] + segment.X_OT[2] + 0.10, abs=0.01)
    assert seed.diagnostics.ik_success and seed.diagnostics.ik_error_m < 1e-3
    assert segment.anchor_offset_m < 0.003
    assert seed.plan.joint_targets.shape == (1, T, 7)
    np.testing.assert_array_equal(seed.plan.gripper_targets[0], command)
    again = seed_block(track)
    np.testing.assert_array_equal(again.tcp_path, seed.tcp_path)


def test_the_zero_change_is_the_seed_exactly(kin):
    seed = seed_block(block_track(noise=0.002))
    param = seed.parameterization(12)
    assert param.dimension == 6 * 12 + 1 and param.bounds.contains(param.zero)
    np.testing.assert_array_equal(param.tcp_paths(param.zero[None])[0], seed.tcp_path)
    np.testing.assert_array_equal(param.gripper_commands(param.zero[None])[0], seed.gripper_command())
    plan = param.joint_targets(param.zero[None], kin, tiny_task().scene.robot.base_pose, kin.home)
    np.testing.assert_array_equal(plan.joint_targets, seed.plan.joint_targets)
    # A change is smooth and bounded: one control point moved 5 cm in x moves the path by at most that.
    x = param.zero.copy()
    x[6 * 6] = 0.05
    moved = param.tcp_paths(x[None])[0]
    shift = moved[:, 0] - seed.tcp_path[:, 0]
    assert 0.0 < shift.max() <= 0.05 + 1e-12 and np.all(shift >= -1e-12)
    np.testing.assert_allclose(moved[:, 1:], seed.tcp_path[:, 1:], atol=1e-12)
    # The grasp is kept exactly whatever the change: from moving in to just after the lift.
    anywhere = np.random.default_rng(0).uniform(param.bounds.lower, param.bounds.upper)
    (t0, t1), = seed.grasp_windows_s
    inside = (param.times_s >= t0) & (param.times_s <= t1)
    assert inside.sum() > 10
    np.testing.assert_allclose(param.tcp_paths(anywhere[None])[0][inside], seed.tcp_path[inside], atol=1e-12)
    close, open_ = param.schedules(anywhere[None])
    assert close[0, 0] == seed.grasp_time_s and open_[0, 0] == pytest.approx(seed.release_time_s + anywhere[-1])


def test_an_early_motion_shifts_the_carry_and_a_late_one_is_refused():
    early = seed_block(block_track(t0=0.2, t1=2.0)).segments[0]
    assert early.time_shift_s > 0.8
    assert early.close_s >= 0.8 + 0.5 - 1e-9  # approach (>= 0.8 s) and descent (0.5 s) first
    assert early.carry_scale == pytest.approx(0.6)  # catching up as fast as allowed
    on_time = seed_block(block_track(t0=1.8, t1=3.5)).segments[0]
    assert on_time.time_shift_s == 0.0 and on_time.carry_scale == pytest.approx(1.0)
    squeezed = seed_block(block_track(t0=0.2, t1=4.8))
    assert squeezed.segments[0].carry_scale < 1.0
    assert squeezed.release_time_s <= (T - 1) / FPS
    with pytest.raises(BadInputError, match="no time"):
        seed_block(block_track(t0=4.1, t1=4.7))


def test_a_track_still_moving_at_the_end_keeps_the_gripper_closed():
    seed = seed_block(block_track(t0=2.0, t1=6.0))
    assert seed.segments[0].motion.still_moving_at_end
    assert math.isinf(seed.release_time_s)
    assert seed.gripper_command()[-1] == 1.0


def test_a_turning_object_turns_the_tcp_with_it():
    base = block_track()
    t = np.arange(T) / FPS
    s = np.clip((t - 1.5) / 2.0, 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    quats = quat_from_rotvec(np.stack([np.zeros(T), np.zeros(T), 1.0 * s], axis=1))  # a 1 rad turn about z
    track = ObjectTrack(np.concatenate([base.poses_W[:, :3], quats], axis=1), base.visibility, base.confidence)
    seed = seed_block(track)
    assert seed.diagnostics.ik_success
    i_grasp = int(np.ceil(seed.grasp_time_s * FPS))
    i_release = int(np.floor(seed.release_time_s * FPS))
    turned = quat_angle(seed.tcp_path[i_grasp, 3:], seed.tcp_path[i_release, 3:])
    assert turned == pytest.approx(1.0, abs=0.02)


def test_an_object_held_still_in_the_air_is_not_let_go():
    placed = seed_block(block_track())
    assert abs(placed.segments[0].release_gap_m) < 0.002  # resting on the bowl's top
    held = seed_block(block_track(end=(0.30, 0.05, 0.2), lift_m=0.0))
    assert not held.segments[0].motion.still_moving_at_end
    assert held.segments[0].release_gap_m == pytest.approx(0.175, abs=0.005)  # its bottom above the table, at the stop
    assert math.isinf(held.release_time_s)


def two_blocks_task():
    data = tiny_task().model_dump(mode="json")
    block = next(o for o in data["scene"]["objects"] if o["name"] == "block")
    data["scene"]["objects"].append({**block, "name": "second", "pose": [0.40, 0.10, 0.025, 1.0, 0.0, 0.0, 0.0]})
    data["targets"] = ["block", "second"]
    return TaskSpec.model_validate(data)


def test_two_objects_are_carried_one_after_the_other_in_the_order_they_move(kin):
    task = two_blocks_task()
    clock = ClockSpec(num_frames=241, fps=FPS)  # 10 s
    t = np.arange(241) / FPS

    def moved(start, end, t0, t1):
        s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        p = np.asarray(start) + (s * s * (3 - 2 * s))[:, None] * (np.asarray(end) - np.asarray(start))
        p[:, 2] += 0.4 * s * (1 - s)
        return track_of(p)

    first = moved(START, END, 5.5, 7.5)  # "block" moves second, onto the bowl
    second = moved([0.40, 0.10, 0.025], [0.40, -0.05, 0.025], 1.5, 3.0)
    seed = seed_from_tracks({"block": first, "second": second}, task.scene, ["block", "second"], clock, kin)
    assert [s.object for s in seed.segments] == ["second", "block"]
    assert len(seed.grasps) == 2
    a, b = seed.segments
    assert a.releases and a.open_s < b.close_s  # let go of the first before closing on the second
    command = seed.gripper_command()
    between = (t > a.open_s + 0.25) & (t < b.close_s)
    assert between.any() and np.all(command[between] == 0.0)
    assert seed.diagnostics.ik_success
    # What the tracker says of the first object once the second one moves is not its motion:
    # a track that wanders by 1.5 cm while the hand works on the second object does not delay it.
    wandering = second.poses_W.copy()
    wandering[int(6.5 * FPS):, 2] += 0.015
    again = seed_from_tracks({"block": first, "second": track_of(wandering[:, :3])}, task.scene, ["block", "second"], clock,
                             kin)
    assert [s.object for s in again.segments] == ["second", "block"]
    assert again.segments[0].end_s == pytest.approx(a.end_s, abs=0.1) and again.segments[1].time_shift_s == 0.0
    # A track that never moves is left alone.
    still = track_of(np.tile([0.40, 0.10, 0.025], (241, 1)))
    only = seed_from_tracks({"block": first, "second": still}, task.scene, ["block", "second"], clock, kin)
    assert [s.object for s in only.segments] == ["block"]
    with pytest.raises(BadInputError, match="no handled object moves"):
        seed_from_tracks({"block": track_of(np.tile(START, (241, 1))), "second": still}, task.scene, ["block", "second"],
                         clock, kin)


def test_a_hinged_part_is_pushed_at_its_free_edge(kin):
    """A lid hinged along y at its -x edge, open at 90 degrees, closed by the video: the seed
    pushes the edge's face from the robot's side with the gripper closed, and follows it down."""
    data = tiny_task().model_dump(mode="json")
    data["scene"]["objects"] = [
        {"name": "box", "shape": {"type": "box", "size": [0.16, 0.16, 0.08]}, "pose": [0.55, 0.0, 0.04, 1, 0, 0, 0], "fixed": True},
        {"name": "lid", "shape": {"type": "box", "size": [0.16, 0.16, 0.01]}, "pose": [0.55, 0.0, 0.085, 1, 0, 0, 0],
         "attached": {"parent": "box", "axis": [0.0, -1.0, 0.0], "anchor": [-0.08, 0.0, 0.045], "range_rad": [0.0, 2.0],
                      "initial_rad": 1.5}},
    ]
    data["targets"], data["context"], data["irrelevant"], data["relations"], data["success"] = ["lid"], [], [], [], None
    task = TaskSpec.model_validate(data)
    from caster_core.scene import hinge_transform, initial_poses

    X_WB = initial_poses(task.scene)["box"]
    hinge = task.scene.object("lid").attached
    X_BL = np.linalg.inv(X_WB) @ pose_to_matrix(np.asarray(task.scene.object("lid").pose))
    t = np.arange(T) / FPS
    angle = 1.5 * (1.0 - np.clip((t - 1.5) / 2.0, 0.0, 1.0))
    poses = np.stack([matrix_to_pose(X_WB @ hinge_transform(hinge, a) @ X_BL) for a in angle])
    seed = seed_from_tracks({"lid": ObjectTrack(poses, np.ones(T, bool), np.ones(T))}, task.scene, ["lid"], CLOCK, kin)
    (segment,) = seed.segments
    assert segment.kind == "push" and segment.grasp is None
    assert seed.gripper_command()[int(0.3 * FPS)] == 1.0  # closed before it reaches the lid
    contact = int(np.ceil(segment.contact_s * FPS))
    # At contact the TCP is on the robot's side of the standing lid, below its free edge.
    edge_x = 0.55 - 0.08
    assert seed.tcp_path[contact, 0] < edge_x - 0.005
    assert 0.085 + 0.08 < seed.tcp_path[contact, 2] < 0.085 + 0.16
    # It follows the lid down: at the end of the push the TCP is just above the closed lid.
    end = int(np.floor(segment.end_s * FPS))
    assert seed.tcp_path[end, 2] == pytest.approx(0.09 + 0.013, abs=0.01)
    assert seed.diagnostics.ik_success


def test_seed_inputs_are_checked(kin):
    task = tiny_task()
    short = track_of(np.zeros((50, 3)))
    with pytest.raises(BadInputError, match="frames"):
        seed_block(short)
    with pytest.raises(BadInputError, match="no object named"):
        seed_from_tracks({"banana": block_track()}, task.scene, ["banana"], CLOCK, kin)
    with pytest.raises(BadInputError, match="no track"):
        seed_from_tracks({}, task.scene, ["block"], CLOCK, kin)
    with pytest.raises(BadInputError, match="grasp 9"):
        seed_block(block_track(), grasp_rank={"block": 9})


def test_a_carry_hidden_from_the_camera_is_lifted_over_what_stands_between():
    # The straight line from the block's start to its place on the bowl, seen only at its ends
    # (hidden for 2 s): a pick and place the camera did not see, lifted so that the block's
    # bottom clears the bowl's top (0.04 m) by HIDDEN_CARRY_CLEARANCE_M.
    straight = block_track(lift_m=0.0)
    t = np.arange(T) / FPS
    seen = (t < 1.5) | (t > 3.5)
    hidden = ObjectTrack(straight.poses_W, seen, np.ones(T))

    def carried_height(track):
        seed = seed_block(track)
        (segment,) = seed.segments
        during = (t >= segment.contact_s) & (t <= segment.end_s)
        return float(np.max(seed.tcp_path[during, 2] - segment.X_OT[2]))

    assert carried_height(straight) < END[2] + 0.005
    assert carried_height(hidden) == pytest.approx(0.04 + HIDDEN_CARRY_CLEARANCE_M + 0.025, abs=0.005)
    # A shorter gap (a hand covering the block while it grasps) is filled along the line.
    briefly = ObjectTrack(straight.poses_W, (t < 2.0) | (t > 2.5), np.ones(T))
    assert carried_height(briefly) < END[2] + 0.005


def test_two_objects_that_start_together_are_refused_for_lack_of_time_not_as_still(kin):
    # One hand: the second can only be reached after the first is put down, and its motion is
    # over by then. (Cut at the other's onset, neither track moves at all; that is not the cause.)
    task = two_blocks_task()
    t = np.arange(T) / FPS
    s = np.clip((t - 1.5) / 2.0, 0.0, 1.0)[:, None]
    first = track_of(START + s * (END - START))
    second = track_of(np.array([0.40, 0.10, 0.025]) + s * np.array([0.0, -0.15, 0.0]))
    with pytest.raises(BadInputError, match="leaves no time"):
        seed_from_tracks({"block": first, "second": second}, task.scene, ["block", "second"], CLOCK, kin)
