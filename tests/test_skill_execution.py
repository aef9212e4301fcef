"""The kinematic side of running learned skills: the straight Cartesian path between sampled
waypoints, its joint path and check, and the retiming to the joint velocity limits."""

import numpy as np
import pytest

from caster_core.geometry import matrix_to_quat, pose_to_matrix, quat_angle, quat_from_rotvec, quat_multiply, quat_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.skill_execution import cartesian_path, ik_path, retimed


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load("panda")


def _down(position, yaw=0.0):
    """A 4x4 TCP pose at ``position`` pointing down, turned by ``yaw`` about the vertical."""
    q = quat_multiply(quat_from_rotvec([0.0, 0.0, yaw]), quat_from_rotvec([np.pi, 0.0, 0.0]))
    return pose_to_matrix(np.concatenate([position, q]))


def test_cartesian_path_steps_evenly_and_lands_on_every_waypoint():
    start = _down([0.4, 0.0, 0.4])
    waypoints = np.stack([_down([0.4, 0.0, 0.4]), _down([0.5, 0.05, 0.3], yaw=0.4), _down([0.5, 0.05, 0.3], yaw=0.0)])
    poses, along = cartesian_path(start, waypoints, max_step_m=0.01, max_step_rad=0.05)
    assert poses.shape == (len(along), 4, 4)
    # the first waypoint is where the path starts: one point, on it
    assert along[0] == 0.0 and np.allclose(poses[0], waypoints[0])
    for k in range(3):  # every waypoint is on the path, exactly where its index says
        assert np.allclose(poses[np.flatnonzero(along == k)[0]], waypoints[k])
    assert np.all(np.diff(along) > 0) and along[-1] == 2.0
    shifts = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    turns = [quat_angle(matrix_to_quat(a[:3, :3]), matrix_to_quat(b[:3, :3])) for a, b in zip(poses[:-1], poses[1:])]
    assert shifts.max() <= 0.01 + 1e-12 and max(turns) <= 0.05 + 1e-9
    # the second segment is straight: every point on the line between its ends
    middle = poses[(along > 0) & (along <= 1), :3, 3]
    direction = (waypoints[1, :3, 3] - waypoints[0, :3, 3]) / np.linalg.norm(waypoints[1, :3, 3] - waypoints[0, :3, 3])
    off_line = (middle - waypoints[0, :3, 3]) - np.outer((middle - waypoints[0, :3, 3]) @ direction, direction)
    assert np.abs(off_line).max() < 1e-12
    # the last segment only turns, in 0.4 / 0.05 = 8 steps
    assert np.count_nonzero(along > 1) == 8 and np.allclose(poses[along > 1, :3, 3], [0.5, 0.05, 0.3])


def test_ik_path_follows_a_reachable_path_and_refuses_an_unreachable_one(kin):
    X_WB = np.eye(4)
    q0 = kin.home
    X_from = pose_to_matrix(kin.tcp_pose(q0))
    target = X_from.copy()
    target[:3, 3] += [0.1, 0.1, -0.15]
    q, along, ok = ik_path(kin, X_WB, target[None], q0)
    assert ok and q.shape == (len(along), 7) and along[-1] == 0.0
    reached = kin.tcp_pose(q)[:, :3]
    line = X_from[:3, 3] + np.outer(along + 1.0, target[:3, 3] - X_from[:3, 3])
    assert np.abs(reached - line).max() < 1e-3  # on the straight line, point by point
    assert ((q >= kin.lower) & (q <= kin.upper)).all()
    far = target.copy()
    far[:3, 3] = [1.5, 0.0, 0.3]  # beyond the Panda's reach
    assert not ik_path(kin, X_WB, far[None], q0)[2]


def test_ik_path_goes_through_a_fast_turn_in_joint_space(kin):
    X_WB = np.eye(4)
    q0 = kin.home
    X_from = pose_to_matrix(kin.tcp_pose(q0))
    turned = np.eye(4)
    turned[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # a quarter turn about y
    slow = [X_from.copy() for _ in range(3)]
    for k, x in enumerate(slow):
        x[:3, 3] += [0.0, 0.0, -0.02 * (k + 1)]
    during = X_from.copy()  # the hand halfway through the turn, where a joint-space move happens to pass
    during[:3, :3] = X_from[:3, :3] @ quat_to_matrix(quat_from_rotvec([0.0, 1.3, 0.0]))  # faster than a straight move turns
    during[:3, 3] = slow[-1][:3, 3] + [0.03, 0.0, 0.0]
    after = slow[-1].copy()
    after[:3, :3] = X_from[:3, :3] @ turned[:3, :3]
    after[:3, 3] += [0.02, 0.0, 0.0]
    waypoints = np.stack([*slow, during, after])
    q, along, ok = ik_path(kin, X_WB, waypoints, q0)
    assert ok and np.all(np.diff(along) > 0) and along[-1] == 4.0
    steps = np.abs(np.diff(np.concatenate([q0[None], q]), axis=0)).max(axis=1)
    assert steps.max() <= 0.05 + 1e-9  # the joint-space move comes in small steps
    end = kin.tcp_pose(q[-1])
    assert np.linalg.norm(end[:3] - after[:3, 3]) < 1e-3
    assert quat_angle(end[3:], matrix_to_quat(after[:3, :3])) < 1e-2
    # the Cartesian start is still followed straight: the first waypoints lie on the path
    for k in range(3):
        assert np.linalg.norm(kin.tcp_pose(q[np.flatnonzero(along == k)[0]])[:3] - slow[k][:3, 3]) < 1e-3


def test_retimed_keeps_the_spacing_unless_a_joint_would_be_too_fast():
    limits = np.array([1.0, 2.0])
    q_from = np.zeros(2)
    along = np.array([-0.5, 0.0, 1.0])  # halfway to waypoint 0, waypoint 0, waypoint 1
    slow = np.array([[0.01, 0.0], [0.02, 0.0], [0.03, 0.0]])
    np.testing.assert_allclose(retimed(slow, along, q_from, 0.2, limits), [0.1, 0.2, 0.4])
    fast = np.array([[0.01, 0.0], [0.02, 0.0], [0.02, 1.0]])  # joint 2 moves 1 rad: 0.5 s at 2 rad/s
    np.testing.assert_allclose(retimed(fast, along, q_from, 0.2, limits), [0.1, 0.2, 0.7])


def test_the_skill_table_counts_how_often_each_entity_moved():
    from caster_core.skill_execution import skill_table
    from caster_core.skills import SkillExample, actions_from_poses, pose_to_9d

    still = pose_to_9d(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    nudged = pose_to_9d(np.array([0.03, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    start = actions_from_poses(np.array([[0.3, 0.0, 0.4, 0.0, 1.0, 0.0, 0.0]]), np.zeros(1))[0]

    def example(effect: np.ndarray) -> SkillExample:
        return SkillExample(skill="place[mug,peg]", entities=("mug", "peg"), points=np.zeros((1, 3), np.float32),
                            point_entity=np.zeros(1, np.int64), X_WA=np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), start=start,
                            actions=np.repeat(start[None], 4, axis=0), effects=np.stack([effect, still]), duration_s=2.0)

    table = skill_table([example(nudged), example(still), example(still), example(still)])
    assert table["place[mug,peg]"]["moved"] == [0.25, 0.0]  # the mug in one example of four, the peg never
