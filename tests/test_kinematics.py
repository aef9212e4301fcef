import numpy as np
import pinocchio as pin
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import quat_angle, quat_from_rotvec, quat_multiply, quat_to_matrix, rotvec_from_quat
from caster_core.kinematics import IKResult, RobotKinematics
from caster_core.robots import robot_description


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load(robot_description("panda"))


def top_down(position, yaw=0.0):
    """Poses (..., 7) with the TCP pointing straight down, turned by ``yaw`` about the vertical."""
    position = np.asarray(position, dtype=float)
    q = quat_multiply(quat_from_rotvec([0.0, 0.0, yaw]), quat_from_rotvec([np.pi, 0.0, 0.0]))
    return np.concatenate([position, np.broadcast_to(q, position.shape[:-1] + (4,))], axis=-1)


def test_model_is_the_seven_arm_joints_with_urdf_limits(kin):
    assert kin.num_joints == 7 and kin.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    np.testing.assert_allclose(kin.lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(kin.upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    with pytest.raises(ValueError):
        kin.lower[0] = 0.0
    assert RobotKinematics.load("panda").num_joints == 7


def test_home_tcp_is_over_the_table_pointing_down(kin):
    X = kin.tcp_pose(kin.home)
    np.testing.assert_allclose(X[:3], [0.3070, 0.0, 0.4869], atol=2e-4)
    R = quat_to_matrix(X[3:])
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-6)
    # All joints at zero: the arm stands up with the hand pointing down, 0.088 m in front
    # (a4 + a5 + a7 of the Panda's DH table) at 0.333 + 0.316 + 0.384 - 0.107 - 0.1034 m.
    np.testing.assert_allclose(kin.tcp_pose(np.zeros(7))[:3], [0.088, 0.0, 0.8226], atol=1e-9)
    np.testing.assert_allclose(kin.tcp_matrix(kin.home)[:3, 3], X[:3])


def test_batched_fk_matches_pinocchio(kin):
    q = kin.random_configurations(24, seed=3).reshape(4, 6, 7)
    X = kin.tcp_pose(q)
    assert X.shape == (4, 6, 7)
    model = kin.model
    data = model.createData()
    frame = model.getFrameId("panda_hand_tcp")
    for qi, Xi in zip(q.reshape(-1, 7), X.reshape(-1, 7)):
        pin.forwardKinematics(model, data, qi)
        pin.updateFramePlacement(model, data, frame)
        np.testing.assert_allclose(Xi[:3], data.oMf[frame].translation, atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(Xi[3:]), data.oMf[frame].rotation, atol=1e-12)


def test_jacobian_matches_finite_differences(kin):
    h = 1e-6
    for q in kin.random_configurations(5, seed=4):
        J = kin.tcp_jacobian(q)
        assert J.shape == (6, 7)
        numeric = np.empty((6, 7))
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            plus, minus = kin.tcp_pose(q + dq), kin.tcp_pose(q - dq)
            numeric[:3, j] = (plus[:3] - minus[:3]) / (2 * h)
            # Angular velocity in base axes: log(R+ R-^T) / 2h.
            rel = quat_multiply(plus[3:], minus[3:] * [1, -1, -1, -1])
            numeric[3:, j] = rotvec_from_quat(rel) / (2 * h)
        np.testing.assert_allclose(J, numeric, atol=1e-6)
        # The numpy chain the solver iterates gives the same Jacobian as Pinocchio.
        _, _, chain = kin._chain(q[None], jacobian=True)
        np.testing.assert_allclose(chain[0], J, atol=1e-12)


def test_ik_round_trips_reachable_poses(kin):
    rng = np.random.default_rng(5)
    q_true = kin.random_configurations(20, seed=5)
    targets = kin.tcp_pose(q_true)
    starts = np.clip(q_true + rng.normal(0.0, 0.2, q_true.shape), kin.lower, kin.upper)
    for target, start in zip(targets, starts):
        result = kin.solve_ik(target, start)
        assert result.success.shape == (1,) and result.success[0]
        X = kin.tcp_pose(result.q[0])
        assert np.linalg.norm(X[:3] - target[:3]) <= 1e-4
        assert quat_angle(X[3:], target[3:]) <= 1e-3
        assert result.position_error_m[0] <= 1e-4 and result.rotation_error_rad[0] <= 1e-3


def test_top_down_tabletop_targets_from_home(kin):
    rng = np.random.default_rng(6)
    targets = np.array([
        top_down([rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.02, 0.3)], rng.uniform(-1.5, 1.5))
        for _ in range(30)
    ])
    result = kin.solve_ik_batch(targets[:, None], kin.home)
    assert result.q.shape == (30, 1, 7)
    assert result.success.all()


def test_joint_limits_hold_for_every_output(kin):
    rng = np.random.default_rng(7)
    targets = np.concatenate([kin.tcp_pose(kin.random_configurations(15, seed=7)),
                              top_down(rng.uniform(-1.2, 1.2, (15, 3)))])
    for restarts in (0, 3):
        result = kin.solve_ik_batch(targets[:, None], kin.home, restarts=restarts, max_iterations=60)
        assert np.all(result.q >= kin.lower) and np.all(result.q <= kin.upper)
        assert np.all(np.isfinite(result.q))


def test_unreachable_target_is_reported(kin):
    target = top_down([2.0, 0.0, 0.3])
    result = kin.solve_ik(target, kin.home, restarts=2)
    assert not result.success[0] and not result.all_success
    assert result.position_error_m[0] > 1.0
    assert np.all(result.q >= kin.lower) and np.all(result.q <= kin.upper)
    # The best attempt reaches towards the target: the arm is stretched out along +x.
    assert kin.tcp_pose(result.q[0])[0] > 0.6
    # An attempt that stops improving ends long before max_iterations.
    assert result.iterations[0] < 3 * 200


def test_batch_equals_per_path(kin):
    rng = np.random.default_rng(8)
    s = np.linspace(0.0, 1.0, 15)[:, None]
    paths = []
    for _ in range(9):
        start, goal = rng.uniform([0.3, -0.3, 0.05], [0.6, 0.3, 0.4], (2, 3))
        paths.append([top_down(start + si * (goal - start), yaw=0.5 * si) for si in s[:, 0]])
    paths = np.array(paths)
    paths[4, 7:, 0] += 1.5  # one path leaves the workspace half-way
    batch = kin.solve_ik_batch(paths, kin.home, restarts=1)
    assert batch.q.shape == (9, 15, 7) and batch.success.shape == (9, 15)
    assert not batch.success[4, 7:].any() and batch.success[np.arange(9) != 4].all()
    for b, path in enumerate(paths):
        alone = kin.solve_ik(path, kin.home, restarts=1)
        np.testing.assert_allclose(alone.q, batch.q[b], atol=1e-9)
        np.testing.assert_array_equal(alone.success, batch.success[b])
        np.testing.assert_array_equal(alone.iterations, batch.iterations[b])
    per_start = kin.solve_ik_batch(paths[:2], np.stack([kin.home, kin.home]))
    np.testing.assert_allclose(per_start.q, batch.q[:2], atol=1e-9)


def test_warm_start_tracks_a_path_smoothly(kin):
    s = np.linspace(0.0, 1.0, 40)
    path = np.array([top_down([0.45, -0.25 + 0.5 * si, 0.2 + 0.1 * np.sin(np.pi * si)]) for si in s])
    result = kin.solve_ik(path, kin.home)
    assert result.all_success
    assert np.all(result.iterations[1:] <= 3)
    assert np.max(np.abs(np.diff(result.q, axis=0))) < 0.1


def test_restarts_are_deterministic_and_help(kin):
    targets = kin.tcp_pose(kin.random_configurations(25, seed=9))[:, None]
    plain = kin.solve_ik_batch(targets, kin.home)
    first = kin.solve_ik_batch(targets, kin.home, restarts=10, seed=1)
    again = kin.solve_ik_batch(targets, kin.home, restarts=10, seed=1)
    np.testing.assert_array_equal(first.q, again.q)
    np.testing.assert_array_equal(first.success, again.success)
    assert first.success.sum() > plain.success.sum()
    assert first.success.sum() >= 23
    # Restarts only touch the waypoints the warm start failed.
    np.testing.assert_array_equal(first.q[plain.success], plain.q[plain.success])


def test_posture_pull_keeps_the_arm_near_its_start(kin):
    # Go round a loop twice back to the first pose: without the pull the redundant joint
    # drifts along the null space (0.36 rad here), with it the arm comes back where it began.
    angle = np.linspace(0.0, 4 * np.pi, 120)
    path = np.array([top_down([0.5 + 0.15 * np.cos(a), 0.15 * np.sin(a), 0.25], yaw=0.6 * np.sin(a)) for a in angle])
    start = kin.solve_ik(path[0], kin.home).q[0]
    plain = kin.solve_ik(path, start)
    pulled = kin.solve_ik(path, start, posture_gain=0.2)
    assert plain.all_success and pulled.all_success
    drift_plain = np.abs(plain.q[-1] - start).max()
    drift_pulled = np.abs(pulled.q[-1] - start).max()
    assert drift_plain > 0.1
    assert drift_pulled < 0.01


def test_ik_result_is_frozen_and_checked():
    result = IKResult(q=np.zeros((2, 7)), success=[True, False], position_error_m=[0, 1], rotation_error_rad=[0, 0],
                      iterations=[1, 2])
    with pytest.raises(ValueError):
        result.q[0, 0] = 1.0
    with pytest.raises(ValueError, match="leading shape"):
        IKResult(q=np.zeros((3, 7)), success=[True], position_error_m=[0], rotation_error_rad=[0], iterations=[1])


def test_bad_inputs_raise_clear_errors(kin):
    target = kin.tcp_pose(kin.home)
    with pytest.raises(BadInputError, match=r"must be \(\.\.\., 7\)"):
        kin.tcp_pose(np.zeros(6))
    with pytest.raises(BadInputError, match="outside the joint limits"):
        kin.solve_ik(target, np.zeros(7))  # joint 4 must be negative
    with pytest.raises(BadInputError, match="non-finite"):
        kin.solve_ik(np.full(7, np.nan), kin.home)
    with pytest.raises(BadInputError, match=r"\(B, T, 7\)"):
        kin.solve_ik_batch(target[None], kin.home)
    with pytest.raises(BadInputError, match="damping"):
        kin.solve_ik(target, kin.home, damping=0.0)
    with pytest.raises(BadInputError, match="no robot named"):
        RobotKinematics.load("pnda")
