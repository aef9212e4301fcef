"""The grasp each paper task's objects get, chosen on their geometry alone (shared by every
method: caster_core.grasps.rank_grasps; a part on a hinge is pushed, caster_core.seeding)."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.grasps import rank_grasps
from caster_core.kinematics import RobotKinematics
from caster_tasks.suite import PaperSuite

# task, object, grasp kind, part it closes on, largest horizontal offset of the TCP from the object's origin (m)
EXPECTED = [
    ("banana_in_pan", "banana", "top", None, 0.005),          # a lying capsule: across its body at the centre
    ("block_in_basket", "block", "top", None, 0.005),         # compact: across the body at the centre of mass
    ("pick_without_collision", "block", "top", None, 0.005),
    ("plate_orange", "orange", "top", None, 0.005),
    ("draw_on_whiteboard", "marker", "top", None, 0.005),
    ("toast_bread", "bread", "top", None, 0.005),             # across the slice's thickness
    ("pour_cup", "cup", "side", None, 0.005),                 # holds water: from the side, its mouth free
    ("pour_kettle", "kettle", "side", None, 0.005),
    ("stack_bowl", "small_bowl", "rim", None, 0.06),          # wider than the gripper opens: by its rim
    ("cover_bucket", "lid", "top", "knob", 0.005),            # a lid too wide to hold: by its knob
]


@pytest.fixture(scope="module")
def kinematics() -> RobotKinematics:
    return RobotKinematics.load("panda")


@pytest.mark.parametrize("task_name, name, kind, part, offset", EXPECTED)
def test_each_object_gets_the_grasp_its_geometry_suits(kinematics, task_name, name, kind, part, offset):
    task = PaperSuite().load(task_name)
    best = rank_grasps(task.scene, name, None, kinematics)[0]
    assert best.candidate.kind == kind and best.candidate.part == part
    assert float(np.linalg.norm(best.X_OT[:2])) <= offset
    assert best.collision_free and best.reachable_at_start
    if kind == "rim":
        assert best.candidate.width_m < 0.01  # across the wall, not the body
