"""Collision spheres and worlds: the Panda at home is free in an empty world and above its
table, a point at the hand or a raised table collides, segments are checked densely, shapes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from caster_core.collision import CollisionWorld, robot_spheres, segment_states
from caster_core.errors import BadInputError
from caster_core.kinematics import RobotKinematics


@pytest.fixture(scope="module")
def spheres():  # noqa: ANN201
    return robot_spheres("panda")


@pytest.fixture(scope="module")
def home(spheres) -> np.ndarray:  # noqa: ANN001
    return spheres.kinematics.home


def shifted() -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90 deg about z
    X[:3, 3] = [0.3, -0.1, 0.05]
    return X


def test_joint_frames_match_pinocchio_and_tcp_pose_is_unchanged() -> None:
    kinematics = RobotKinematics.load("panda")
    q = kinematics.random_configurations(5, 3)
    frames = kinematics.joint_frames(q)
    assert frames.shape == (5, 7, 4, 4)
    assert kinematics.joint_frames(q[0]).shape == (7, 4, 4)
    data = kinematics.model.createData()
    for row, frame in zip(q, frames, strict=True):
        pin.forwardKinematics(kinematics.model, data, row)
        for j in range(7):
            np.testing.assert_allclose(frame[j], data.oMi[j + 1].homogeneous, atol=1e-12)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = kinematics._chain(q[:1], jacobian=False)[1][0], kinematics._chain(q[:1], jacobian=False)[0][0]
    np.testing.assert_array_equal(kinematics.tcp_matrix(q[0]), X)


def test_spheres_cover_arm_hand_and_fingers_not_the_base(spheres) -> None:  # noqa: ANN001
    assert spheres.count == len(spheres.radii) == len(spheres.joint) == len(spheres.links) == spheres.centres_J.shape[0]
    assert spheres.centres_J.shape == (spheres.count, 3)
    links = set(spheres.links)
    assert {f"panda_link{i}" for i in range(1, 8)} | {"panda_hand", "panda_leftfinger", "panda_rightfinger"} == links
    assert np.all((spheres.radii > 0.01) & (spheres.radii < 0.15))
    assert robot_spheres("panda") is spheres  # cached


def test_centres_shapes_and_base_pose(spheres, home) -> None:  # noqa: ANN001
    q = np.stack([home, home + 0.1])
    centres_B = spheres.centres_B(q)
    assert centres_B.shape == (2, spheres.count, 3)
    X = shifted()
    centres_W = spheres.centres_W(q, X)
    np.testing.assert_allclose(centres_W, centres_B @ X[:3, :3].T + X[:3, 3])
    # the fingers' spheres straddle the TCP, a few cm from it
    tcp = spheres.kinematics.tcp_pose(home)[:3]
    fingers = [k for k, link in enumerate(spheres.links) if link.endswith("finger")]
    assert np.all(np.linalg.norm(centres_B[0, fingers] - tcp, axis=1) < 0.08)


def test_home_is_free_in_an_empty_world_and_above_the_table(home) -> None:  # noqa: ANN001
    empty = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), table_z=-10.0)
    assert empty.in_collision(home[None]).tolist() == [False]
    table = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), table_z=0.0)
    assert table.in_collision(home[None]).tolist() == [False]
    raised = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), table_z=0.45)  # the fingers hang to about 0.47 m
    assert raised.in_collision(home[None]).tolist() == [True]


def test_a_point_at_the_hand_collides_and_far_points_do_not(spheres, home) -> None:  # noqa: ANN001
    X = shifted()
    hand = spheres.centres_W(home[None], X)[0, spheres.links.index("panda_hand")]
    far = hand + np.array([[2.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, 2.0]])
    assert CollisionWorld("panda", X, far, table_z=0.0).in_collision(home[None]).tolist() == [False]
    world = CollisionWorld("panda", X, np.concatenate([far, hand[None]]), table_z=0.0)
    moved = home.copy()
    moved[0] += 1.0  # the hand swings 0.3 m away
    assert world.in_collision(np.stack([home, moved])).tolist() == [True, False]


def test_margin_counts(spheres, home) -> None:  # noqa: ANN001
    centres = spheres.centres_W(home[None], np.eye(4))[0]
    points = np.random.default_rng(0).uniform([-0.3, -0.4, 0.2], [0.5, 0.4, 0.9], size=(20000, 3))
    clearance = np.min(np.linalg.norm(points[:, None] - centres[None], axis=-1) - spheres.radii, axis=1)
    near = points[(clearance > 0.002) & (clearance < 0.008)][:1]  # 2 to 8 mm outside every sphere
    assert len(near) == 1
    assert CollisionWorld("panda", np.eye(4), near, 0.0, margin_m=0.01).in_collision(home[None]).tolist() == [True]
    assert CollisionWorld("panda", np.eye(4), near, 0.0, margin_m=0.0).in_collision(home[None]).tolist() == [False]


def test_without_a_table_nothing_below_counts(home) -> None:  # noqa: ANN001
    low = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), 2.0)  # a table top above the arm
    assert low.in_collision(home[None]).tolist() == [True]
    assert CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), None).in_collision(home[None]).tolist() == [False]


def test_a_negative_margin_lets_spheres_sink_that_far(spheres, home) -> None:  # noqa: ANN001
    centres = spheres.centres_W(home[None], np.eye(4))[0]
    points = np.random.default_rng(1).uniform([-0.3, -0.4, 0.2], [0.5, 0.4, 0.9], size=(20000, 3))
    depth = -np.min(np.linalg.norm(points[:, None] - centres[None], axis=-1) - spheres.radii, axis=1)
    inside = points[(depth > 0.004) & (depth < 0.008)][:1]  # 4 to 8 mm into a sphere
    assert len(inside) == 1
    assert CollisionWorld("panda", np.eye(4), inside, -1.0, margin_m=0.0).in_collision(home[None]).tolist() == [True]
    assert CollisionWorld("panda", np.eye(4), inside, -1.0, margin_m=-0.01).in_collision(home[None]).tolist() == [False]
    with pytest.raises(BadInputError, match="smallest sphere"):
        CollisionWorld("panda", np.eye(4), inside, -1.0, margin_m=-float(spheres.radii.min()))


@pytest.mark.parametrize("low, high", [([0.2, -0.4, 0.0], [0.7, 0.4, 0.7]), ([-1.5, -1.5, 0.0], [1.5, 1.5, 1.2])],
                         ids=["1 cm cells", "coarser cells, points beyond reach"])
def test_distance_grid_agrees_with_brute_force(spheres, low, high) -> None:  # noqa: ANN001
    points = np.random.default_rng(0).uniform(low, high, size=(300, 3))
    world = CollisionWorld("panda", np.eye(4), points, table_z=-1.0)
    q = spheres.kinematics.random_configurations(300, 1)
    centres = spheres.centres_W(q, np.eye(4))
    distance = np.linalg.norm(centres[:, :, None] - points[None, None], axis=-1)
    brute = np.any(distance < (spheres.radii + world.margin_m)[None, :, None], axis=(1, 2))
    assert 0 < brute.sum() < len(q)
    np.testing.assert_array_equal(world.in_collision(q), brute)
    # no sphere reaches farther than reach_m
    assert np.max(np.linalg.norm(centres, axis=-1) + spheres.radii) <= spheres.reach_m


def test_segments_are_checked_densely(spheres, home) -> None:  # noqa: ANN001
    states, owner = segment_states(np.stack([home, home]), np.stack([home + 0.26, home]), 0.05)
    assert states.shape == (7 + 2, 7) and owner.tolist() == [0] * 7 + [1] * 2
    np.testing.assert_array_equal(states[6], home + 0.26)
    assert np.max(np.abs(np.diff(states[:7], axis=0))) <= 0.05 + 1e-12
    # a point in the middle of a swing: both ends free, the swing is not
    a, b, mid = home.copy(), home.copy(), home.copy()
    a[0], b[0] = -1.2, 1.2
    hand = spheres.centres_W(mid[None], np.eye(4))[0, spheres.links.index("panda_hand")]
    world = CollisionWorld("panda", np.eye(4), hand[None], table_z=0.0)
    assert world.in_collision(np.stack([a, b])).tolist() == [False, False]
    assert not world.path_free(np.stack([a, b]))
    assert world.segments_free(np.stack([a, a]), np.stack([b, a])).tolist() == [False, True]
    assert world.path_free(np.stack([a, a]))


def test_bad_input_is_a_clear_error(home) -> None:  # noqa: ANN001
    world = CollisionWorld("panda", np.eye(4), np.zeros((0, 3)), 0.0)
    with pytest.raises(BadInputError, match=r"\(N, 7\)"):
        world.in_collision(home)
    with pytest.raises(BadInputError, match="points_W"):
        CollisionWorld("panda", np.eye(4), np.zeros((4, 2)), 0.0)
    with pytest.raises(BadInputError, match="X_WB"):
        CollisionWorld("panda", np.eye(3), np.zeros((0, 3)), 0.0)
    with pytest.raises(BadInputError, match="no robot named"):
        CollisionWorld("pandas", np.eye(4), np.ones((1, 3)), 0.0)
    with pytest.raises(BadInputError, match="max_step_rad"):
        world.path_free(np.stack([home, home]), max_step_rad=0.0)
