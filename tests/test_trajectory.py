import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import (
    IDENTITY_POSE,
    compose_poses,
    quat_angle,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
)
from caster_core.kinematics import RobotKinematics
from caster_core.trajectory import (
    TOP_DOWN_ROTVEC,
    EESpline,
    GripperSchedule,
    JointPlan,
    TrajectoryParameterization,
    fit_spline,
    grasp_transform,
    retarget,
    spline_basis,
)
from caster_core.types import Bounds

TIMES = np.arange(121) / 24.0


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load("panda")


def smooth_path(times):
    """A smooth 5 s TCP path (T, 7) over the table: swings of 0.1-0.15 m, turning up to 0.8 rad."""
    t = np.asarray(times)
    position = np.stack([0.5 + 0.15 * np.cos(t), 0.1 * np.sin(1.3 * t), 0.2 + 0.1 * np.sin(0.7 * t)], axis=-1)
    rho = np.stack([0.3 * np.sin(0.5 * t), 0.2 * np.cos(0.4 * t), 0.8 * np.sin(0.3 * t)], axis=-1)
    q = quat_multiply(quat_from_rotvec(rho), quat_from_rotvec(TOP_DOWN_ROTVEC))
    return np.concatenate([position, q], axis=-1)


def random_spline(seed, P=8):
    rng = np.random.default_rng(seed)
    points = np.concatenate([rng.uniform(0.3, 0.6, (P, 3)), np.array(TOP_DOWN_ROTVEC) + rng.normal(0, 0.3, (P, 3))], axis=1)
    return EESpline(points, 5.0)


def test_basis_is_a_partition_of_unity_with_exact_ends():
    basis = spline_basis(TIMES, 9, 5.0)
    assert basis.shape == (121, 9)
    np.testing.assert_allclose(basis.sum(axis=1), 1.0, atol=1e-12)
    assert basis.min() >= -1e-15
    np.testing.assert_allclose(basis[0], np.eye(9)[0], atol=1e-15)
    np.testing.assert_allclose(basis[-1], np.eye(9)[-1], atol=1e-15)
    # Outside [0, duration] the ends are held.
    np.testing.assert_allclose(spline_basis([-1.0, 7.0], 9, 5.0), np.eye(9)[[0, -1]], atol=1e-15)
    # A straight line for two control points.
    np.testing.assert_allclose(spline_basis([0.0, 1.25, 5.0], 2, 5.0), [[1, 0], [0.75, 0.25], [0, 1]], atol=1e-15)


def test_positions_pass_through_ends_and_near_interior_control_points():
    spline = random_spline(0)
    P, c = spline.num_control_points, spline.control_points[:, :3]
    np.testing.assert_allclose(spline.control_times_s, np.linspace(0, 5, P))
    X = spline.sample(spline.control_times_s)
    np.testing.assert_allclose(X[0, :3], c[0], atol=1e-12)
    np.testing.assert_allclose(X[-1, :3], c[-1], atol=1e-12)
    # At interior control times the path passes through (c[k-1] + 4 c[k] + c[k+1]) / 6.
    np.testing.assert_allclose(X[1:-1, :3], (c[:-2] + 4 * c[1:-1] + c[2:]) / 6, atol=1e-12)
    # ... which is c[k] itself when the neighbours are symmetric about it.
    line = np.concatenate([np.linspace([0.3, 0.0, 0.1], [0.6, 0.2, 0.3], P), np.zeros((P, 3))], axis=1)
    np.testing.assert_allclose(EESpline(line, 5.0).sample(np.linspace(0, 5, P))[:, :3], line[:, :3], atol=1e-12)
    # The whole path stays inside the box of the control points.
    dense = spline.sample(np.linspace(0, 5, 1001))[:, :3]
    assert np.all(dense >= c.min(axis=0) - 1e-12) and np.all(dense <= c.max(axis=0) + 1e-12)


def test_path_is_smooth_across_knots():
    spline = random_spline(1)
    h = 1e-4
    for knot in spline.control_times_s[1:-1]:
        left = (spline.sample([knot])[0, :3] - spline.sample([knot - h])[0, :3]) / h
        right = (spline.sample([knot + h])[0, :3] - spline.sample([knot])[0, :3]) / h
        np.testing.assert_allclose(left, right, atol=1e-2)


def test_rotations_hit_the_end_control_rotations(kin):
    spline = random_spline(2)
    X = spline.sample([0.0, 5.0])
    q_ends = quat_from_rotvec(spline.control_points[[0, -1], 3:])
    assert np.all(quat_angle(X[:, 3:], q_ends) < 1e-6)


def test_rotation_is_continuous_across_the_rotation_vector_wrap():
    # A top-down TCP tilting from -0.3 to +0.3 rad about x: its principal rotation vector
    # jumps from (pi - 0.3) x to -(pi - 0.3) x half-way. The path must not notice.
    P = 7
    tilt = np.linspace(-0.3, 0.3, P)
    unwrapped = np.stack([np.pi + tilt, np.zeros(P), np.zeros(P)], axis=1)
    principal = np.where((np.linalg.norm(unwrapped, axis=1) > np.pi)[:, None],
                         unwrapped * (1 - 2 * np.pi / np.linalg.norm(unwrapped, axis=1))[:, None], unwrapped)
    assert principal[0, 0] > 0 > principal[-1, 0]
    positions = np.tile([0.5, 0.0, 0.2], (P, 1))
    a = EESpline(np.concatenate([positions, unwrapped], axis=1), 5.0).sample(TIMES)
    b = EESpline(np.concatenate([positions, principal], axis=1), 5.0).sample(TIMES)
    assert np.all(quat_angle(a[:, 3:], b[:, 3:]) < 1e-6)
    steps = quat_angle(b[1:, 3:], b[:-1, 3:])
    assert steps.max() < 2 * 0.6 / 120
    # Quaternions are continuous too (no sign flips between neighbouring samples).
    assert np.all(np.sum(b[1:, 3:] * b[:-1, 3:], axis=1) > 0.99)
    # The tilt angle goes monotonically from -0.3 to +0.3 about x.
    z_axis = quat_to_matrix(b[:, 3:])[:, :, 2]
    angle = np.arctan2(z_axis[:, 1], -z_axis[:, 2])
    assert np.all(np.diff(angle) > 0)
    np.testing.assert_allclose([angle[0], angle[-1]], [-0.3, 0.3], atol=1e-9)


def test_turns_beyond_pi_from_the_first_rotation_stay_continuous():
    # Yaw 0 .. 1.5 pi about the vertical in steps of 0.25 pi: relative to the first control
    # rotation the last ones are more than pi away, yet each step is small.
    P = 7
    yaw = np.linspace(0.0, 1.5 * np.pi, P)
    quats = quat_multiply(quat_from_rotvec(np.stack([np.zeros(P), np.zeros(P), yaw], axis=1)), quat_from_rotvec(TOP_DOWN_ROTVEC))
    poses = np.concatenate([np.tile([0.5, 0.0, 0.2], (P, 1)), quats], axis=1)
    X = EESpline.from_poses(poses, 5.0).sample(TIMES)
    x_axis = quat_to_matrix(X[:, 3:])[:, :, 0]
    heading = np.unwrap(np.arctan2(x_axis[:, 1], x_axis[:, 0]))
    assert np.all(np.diff(heading) > 0)
    np.testing.assert_allclose(heading[-1] - heading[0], 1.5 * np.pi, atol=1e-9)


def test_fit_recovers_a_splines_own_control_points():
    spline = random_spline(3, P=10)
    fitted = fit_spline(spline.sample(TIMES), TIMES, 10)
    np.testing.assert_allclose(fitted.control_points[:, :3], spline.control_points[:, :3], atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(fitted.control_poses[:, 3:]), quat_to_matrix(spline.control_poses[:, 3:]),
                               atol=1e-9)
    assert fitted.duration_s == pytest.approx(5.0)


def test_fit_follows_a_smooth_path_within_its_stated_error():
    path = smooth_path(TIMES)
    fitted = fit_spline(path, TIMES, 12)
    X = fitted.sample(TIMES)
    assert np.linalg.norm(X[:, :3] - path[:, :3], axis=1).max() < 1.5e-3
    assert quat_angle(X[:, 3:], path[:, 3:]).max() < 1e-3
    # More control points, smaller error.
    finer = fit_spline(path, TIMES, 16).sample(TIMES)
    assert np.linalg.norm(finer[:, :3] - path[:, :3], axis=1).max() < 0.7e-3


def test_fit_ignores_zero_weight_samples():
    path = smooth_path(TIMES)
    spoiled = path.copy()
    spoiled[40:50, :3] += 0.3  # the object was hidden and the tracker guessed
    weights = np.ones(121)
    weights[40:50] = 0.0
    plain = fit_spline(spoiled, TIMES, 12).sample(TIMES)
    weighted = fit_spline(spoiled, TIMES, 12, weights=weights).sample(TIMES)
    assert np.linalg.norm(weighted[:, :3] - path[:, :3], axis=1).max() < 5e-3
    assert np.linalg.norm(plain[:, :3] - path[:, :3], axis=1).max() > 0.05
    with pytest.raises(BadInputError, match="cannot fix"):
        fit_spline(path[:5], TIMES[:5], 12)
    with pytest.raises(BadInputError, match="weights"):
        fit_spline(path, TIMES, 12, weights=-weights)


def test_gripper_schedule_ramps_between_open_and_closed():
    schedule = GripperSchedule(close_s=1.0, open_s=3.0, ramp_s=0.2)
    t = np.array([0.0, 1.0, 1.1, 1.2, 2.9, 3.0, 3.1, 3.2, 5.0])
    np.testing.assert_allclose(schedule.command(t), [0, 0, 0.5, 1, 1, 1, 0.5, 0, 0], atol=1e-12)
    never_open = GripperSchedule(close_s=1.0, open_s=math.inf).command(TIMES)
    assert never_open[-1] == 1.0 and never_open[0] == 0.0 and np.all(np.diff(never_open) >= 0)
    np.testing.assert_array_equal(GripperSchedule(close_s=math.inf).command(TIMES), 0.0)
    dense = schedule.command(np.linspace(0, 5, 5001))
    assert dense.min() >= 0.0 and dense.max() <= 1.0 and np.abs(np.diff(dense)).max() < 0.01
    with pytest.raises(BadInputError, match="close_s"):
        GripperSchedule(close_s=math.nan)
    with pytest.raises(BadInputError, match="ramp_s"):
        GripperSchedule(close_s=1.0, ramp_s=0.0)


def test_retarget_carries_the_tcp_with_the_object():
    track = smooth_path(TIMES)
    X_OT = np.array([0.0, 0.0, 0.05, *quat_from_rotvec([0.0, 0.0, 0.3])])
    X_WT = retarget(track, X_OT)
    assert X_WT.shape == (121, 7)
    np.testing.assert_allclose(X_WT, compose_poses(track, X_OT), atol=1e-12)
    # The grasp read off one instant gives the TCP path back at every instant.
    np.testing.assert_allclose(grasp_transform(track[30], X_WT[30]), X_OT, atol=1e-12)
    # A 4x4 grasp works the same; the offset is 5 cm along the object's z axis.
    matrix = np.eye(4)
    matrix[2, 3] = 0.05
    np.testing.assert_allclose(np.linalg.norm(retarget(track, matrix)[:, :3] - track[:, :3], axis=1), 0.05, atol=1e-12)
    with pytest.raises(BadInputError, match="X_OT"):
        retarget(track, np.zeros(6))


def parameterization(P=12):
    return TrajectoryParameterization.over_table(P, table_center_xy=(0.5, 0.0), table_size_xy=(1.2, 0.8))


def test_layout_and_bounds():
    par = parameterization()
    assert par.dimension == 6 * 12 + 2 and par.duration_s == pytest.approx(5.0)
    np.testing.assert_allclose(par.times_s, TIMES)
    bounds = par.bounds
    assert isinstance(bounds, Bounds) and bounds.dimension == par.dimension
    np.testing.assert_allclose(bounds.lower[:6], [-0.1, -0.4, 0.0, -0.5, -0.5, -np.pi / 2])
    np.testing.assert_allclose(bounds.upper[66:72], [1.1, 0.4, 0.6, 0.5, 0.5, np.pi / 2])
    np.testing.assert_allclose([bounds.lower[-2], bounds.upper[-1]], [0.0, 5.0])
    with pytest.raises(BadInputError, match="exceeds"):
        TrajectoryParameterization(4, (0, 0, 1), (1, 1, 0), (0, 0, 0), (0, 0, 0))
    with pytest.raises(BadInputError, match="num_control_points"):
        TrajectoryParameterization(1, (0, 0, 0), (1, 1, 1), (0, 0, 0), (0, 0, 0))
    with pytest.raises(BadInputError, match="close_bounds_s"):
        TrajectoryParameterization(4, (0, 0, 0), (1, 1, 1), (0, 0, 0), (0, 0, 0), close_bounds_s=(3.0, 1.0))


def test_rotation_part_reads_as_deviation_from_top_down():
    par = parameterization(P=2)
    v = np.zeros(par.dimension)
    v[3:6] = [0.0, 0.0, 0.4]  # first control point: yawed 0.4 rad about the vertical
    v[6:9] = [0.5, 0.0, 0.3]
    (spline, _), = par.decode(v)
    R = quat_to_matrix(spline.control_poses[:, 3:])
    np.testing.assert_allclose(R[:, :, 2], [[0, 0, -1], [0, 0, -1]], atol=1e-12)  # TCP z points down
    np.testing.assert_allclose(R[0, :, 0], [np.cos(0.4), np.sin(0.4), 0.0], atol=1e-12)


def test_encode_decode_round_trip():
    par = parameterization()
    spline = fit_spline(smooth_path(TIMES), TIMES, 12)
    schedule = GripperSchedule(close_s=1.2, open_s=math.inf)
    v = par.encode(spline, schedule)
    assert v.shape == (par.dimension,) and par.bounds.contains(v)
    assert v[-2] == 1.2 and v[-1] == par.open_bounds_s[1]  # "never" is the upper bound
    (decoded, grip), = par.decode(v)
    np.testing.assert_allclose(decoded.sample(TIMES)[:, :3], spline.sample(TIMES)[:, :3], atol=1e-12)
    assert quat_angle(decoded.sample(TIMES)[:, 3:], spline.sample(TIMES)[:, 3:]).max() < 1e-6
    assert grip.close_s == 1.2 and grip.open_s == 5.0
    np.testing.assert_allclose(grip.command(TIMES), schedule.command(TIMES))
    # Vector -> decode -> encode gives the vector back anywhere in the bounds.
    rng = np.random.default_rng(4)
    bounds = par.bounds
    vectors = rng.uniform(bounds.lower, bounds.upper, (16, par.dimension))
    again = np.array([par.encode(s, g) for s, g in par.decode(vectors)])
    np.testing.assert_allclose(again, vectors, atol=1e-9)
    with pytest.raises(BadInputError, match="control points"):
        par.encode(random_spline(5, P=5), schedule)
    with pytest.raises(BadInputError, match=r"\(B, 74\)"):
        par.decode(np.zeros((2, 73)))


def test_joint_targets_shapes_and_success(kin):
    par = parameterization()
    spline = fit_spline(smooth_path(TIMES), TIMES, 12)
    v = par.encode(spline, GripperSchedule(close_s=2.0, open_s=4.0))
    rng = np.random.default_rng(6)
    vectors = par.bounds.clip(v + rng.normal(0.0, 0.01, (5, par.dimension)))
    vectors[4, 60] = 1.1  # one candidate's late control point far out on the table edge...
    vectors[4, 62] = 0.6  # ... and high: out of the arm's reach
    plan = par.joint_targets(vectors, kin, IDENTITY_POSE, kin.home)
    assert isinstance(plan, JointPlan) and plan.batch_size == 5
    assert plan.joint_targets.shape == (5, 121, 7) and plan.gripper_targets.shape == (5, 121)
    assert plan.tcp_targets.shape == (5, 121, 7)
    np.testing.assert_array_equal(plan.ik_success, [True, True, True, True, False])
    assert np.all(plan.ik_error_m[:4] <= 1e-4) and plan.ik_error_m[4] > 0.01
    assert np.all(plan.joint_targets >= kin.lower) and np.all(plan.joint_targets <= kin.upper)
    np.testing.assert_allclose(plan.gripper_targets[0], GripperSchedule(vectors[0, -2], vectors[0, -1]).command(TIMES))
    np.testing.assert_allclose(kin.tcp_pose(plan.joint_targets[0])[:, :3], plan.tcp_targets[0, :, :3], atol=1e-4)


def test_joint_targets_use_the_base_pose(kin):
    # Moving the robot base and the path together leaves the joint targets unchanged.
    par = parameterization()
    v = par.encode(fit_spline(smooth_path(TIMES), TIMES, 12), GripperSchedule(close_s=2.0))
    X_WB = np.array([0.2, -0.1, 0.05, *quat_from_rotvec([0.0, 0.0, 0.5])])
    moved_path = compose_poses(X_WB, smooth_path(TIMES))
    moved = TrajectoryParameterization(12, (-2, -2, -2), (2, 2, 2), (-4, -4, -4), (4, 4, 4))
    u = moved.encode(fit_spline(moved_path, TIMES, 12), GripperSchedule(close_s=2.0))
    here = par.joint_targets(v, kin, IDENTITY_POSE, kin.home)
    there = moved.joint_targets(u, kin, X_WB, kin.home)
    assert here.ik_success[0] and there.ik_success[0]
    np.testing.assert_allclose(there.joint_targets, here.joint_targets, atol=2e-3)
