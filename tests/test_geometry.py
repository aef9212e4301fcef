import numpy as np
import pytest

from caster_core import geometry as g


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def random_poses(rng, n):
    q = g.normalize_quat(rng.normal(size=(n, 4)))
    return np.concatenate([rng.normal(size=(n, 3)), q], axis=1)


def test_quat_matrix_round_trip(rng):
    q = g.normalize_quat(rng.normal(size=(200, 4)))
    R = g.quat_to_matrix(q)
    assert np.allclose(np.einsum("nij,nkj->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(g.matrix_to_quat(R), q, atol=1e-10)


def test_rotvec_round_trip_including_small_and_near_pi(rng):
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-10, 1e-6], rng.uniform(0, np.pi - 1e-3, 46), [np.pi - 1e-6]])
    rotvec = axes * angles[:, None]
    back = g.rotvec_from_quat(g.quat_from_rotvec(rotvec))
    assert np.allclose(back, rotvec, atol=1e-7)


def test_quat_multiply_matches_matrix_product(rng):
    a = g.normalize_quat(rng.normal(size=(20, 4)))
    b = g.normalize_quat(rng.normal(size=(20, 4)))
    assert np.allclose(g.quat_to_matrix(g.quat_multiply(a, b)), g.quat_to_matrix(a) @ g.quat_to_matrix(b))


def test_compose_and_invert_poses(rng):
    X_AB, X_BC = random_poses(rng, 30), random_poses(rng, 30)
    X_AC = g.compose_poses(X_AB, X_BC)
    assert np.allclose(g.pose_to_matrix(X_AC), g.pose_to_matrix(X_AB) @ g.pose_to_matrix(X_BC))
    identity = g.compose_poses(X_AB, g.invert_pose(X_AB))
    assert np.allclose(identity, np.broadcast_to(g.IDENTITY_POSE, identity.shape), atol=1e-12)


def test_transform_points_and_angle(rng):
    X = random_poses(rng, 1)[0]
    points = rng.normal(size=(5, 3))
    homogeneous = np.concatenate([points, np.ones((5, 1))], axis=1)
    assert np.allclose(g.transform_points(X, points), (g.pose_to_matrix(X) @ homogeneous.T).T[:, :3])
    q = g.quat_from_rotvec([0.0, 0.0, 0.3])
    assert g.quat_angle(q, -q) == pytest.approx(0.0, abs=1e-7)
    assert g.quat_angle(q, g.quat_from_rotvec([0.0, 0.0, -0.2])) == pytest.approx(0.5)


def test_is_valid_pose():
    assert g.is_valid_pose(g.IDENTITY_POSE)
    assert not g.is_valid_pose([0, 0, 0, 2, 0, 0, 0])
    assert not g.is_valid_pose([np.nan, 0, 0, 1, 0, 0, 0])
    assert not g.is_valid_pose(np.zeros(6))
