"""Script.joint_move: a move in joint space to the IK solution from a given seed."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.errors import CasterError
from caster_core.geometry import quat_angle, quat_from_rotvec, quat_multiply
from caster_core.kinematics import RobotKinematics
from caster_tasks.domains.cabinet import LEVEL_SEED_Q, level_rotvec
from caster_tasks.references import Script, home_tcp, script_trajectory
from caster_tasks.suite import PaperSuite


def test_joint_move_blends_the_joints_and_continues_from_the_seeded_solution():
    task = PaperSuite().load("block_in_basket")  # any task: its clock and robot
    kinematics = RobotKinematics.load("panda")
    home = home_tcp(task, kinematics)
    fps = task.clock.fps
    script = Script(home[:3].copy()).move("over", [0.5, 0.0, 0.3], 1.0)
    # A level grasp low over the table: the wrist must turn over, which the IK along a path
    # from a top grasp does not find.
    script.joint_move("turn", [0.5, 0.0, 0.12], 2.0, level_rotvec(0.0), np.array(LEVEL_SEED_Q))
    script.move("in", [0.6, 0.0, 0.12], 1.0)
    q, _ = script_trajectory(task, script, kinematics)
    f0, f1 = int(1.0 * fps), int(3.0 * fps)
    mid = (f0 + f1) // 2
    s = 0.5 * (1.0 - np.cos(np.pi * (mid / fps - 1.0) / 2.0))
    np.testing.assert_allclose(q[mid], q[f0] + s * (q[f1] - q[f0]), atol=1e-9)
    assert abs(q[f1, 4]) > 2.0 > abs(q[f0, 4])  # joint 5 turned over during the move
    for frame, position in ((f1, [0.5, 0.0, 0.12]), (int(4.0 * fps), [0.6, 0.0, 0.12])):
        X = kinematics.tcp_pose(q[frame])
        np.testing.assert_allclose(X[:3], position, atol=2e-3)
    level = script.segments[1]
    wanted = quat_multiply(quat_from_rotvec(level.rotvec), home[3:])
    assert float(quat_angle(kinematics.tcp_pose(q[f1])[3:], wanted)) < 0.02
    # The same waypoints as plain moves: the IK along the path does not find the turned-over wrist.
    plain = Script(home[:3].copy()).move("over", [0.5, 0.0, 0.3], 1.0)
    plain.move("turn", [0.5, 0.0, 0.12], 2.0, rotvec=level_rotvec(0.0)).move("in", [0.6, 0.0, 0.12], 1.0)
    with pytest.raises(CasterError, match="no IK solution"):
        script_trajectory(task, plain, kinematics)
