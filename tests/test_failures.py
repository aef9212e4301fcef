"""The failure breakdown: each hand-made rollout of the tiny task lands in the stage it failed at."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.failures import CATEGORIES, classify_execution, count_categories
from caster_core.testing.fixtures import tiny_task
from caster_core.types import RolloutBatch

T = 40
BLOCK = np.array([0.45, -0.10, 0.025])
ON_BOWL = np.array([0.50, 0.15, 0.065])  # resting on the bowl's top
UNIT = np.array([1.0, 0.0, 0.0, 0.0])


def rollout(block: np.ndarray, tcp: np.ndarray, mug_force: float = 0.0, unstable: bool = False) -> RolloutBatch:
    """One row: the block's positions ``(T, 3)``, the TCP's ``(T, 3)``, the bowl and mug at rest."""
    task = tiny_task()
    poses = np.zeros((1, T, 3, 7))
    for m, obj in enumerate(task.scene.objects):
        poses[0, :, m] = np.asarray(obj.pose)
    poses[0, :, 0, :3] = block
    poses[0, :, :, 3:] = UNIT
    ee = np.concatenate([tcp, np.tile(UNIT, (T, 1))], axis=1)[None]
    return RolloutBatch(object_names=("block", "bowl", "mug"), object_poses=poses, ee_poses=ee,
                        joint_positions=np.zeros((1, T, 7)), peak_contact_force_n=np.array([[0.0, 0.0, mug_force]]),
                        joint_limit_margin=np.array([0.1]), unstable=np.array([unstable]))


def ramp(a: np.ndarray, b: np.ndarray, t0: int, t1: int) -> np.ndarray:
    s = np.clip((np.arange(T) - t0) / (t1 - t0), 0.0, 1.0)[:, None]
    return a + s * (b - a)


GRIPPER = np.where((np.arange(T) >= 8) & (np.arange(T) < 32), 1.0, 0.0)  # closed from frame 8 to 31


def carried(end: np.ndarray = ON_BOWL) -> tuple[np.ndarray, np.ndarray]:
    """The block lifted at frame 10, carried to ``end`` by frame 28; the TCP holds it all along."""
    up = BLOCK + [0.0, 0.0, 0.1]
    block = np.where(np.arange(T)[:, None] < 19, ramp(BLOCK, up, 10, 18), ramp(up, end, 19, 28))
    return block, block.copy()


def test_a_carried_and_placed_block_is_a_success():
    block, tcp = carried()
    assert classify_execution(tiny_task(), rollout(block, tcp), GRIPPER) == "success"
    # What the world shows decides: an IK error that did not spoil the place is still a success.
    assert classify_execution(tiny_task(), rollout(block, tcp), GRIPPER, ik_error_m=0.02) == "success"


@pytest.mark.parametrize("case, expected", [
    ("unstable", "unstable"),
    ("ik", "unreachable"),
    ("never closed near it", "grasp_missed"),
    ("closed but never lifted", "grasp_missed"),
    ("slipped while carried", "dropped"),
    ("placed beside the bowl", "placed_wrong"),
    ("placed, but pushed the mug", "irrelevant_force"),
])
def test_each_failure_lands_in_its_stage(case, expected):
    task = tiny_task()
    block, tcp = carried()
    options = {}
    if case == "unstable":
        batch = rollout(block, tcp, unstable=True)
    elif case == "ik":  # the hand ended 2 cm off its path, and the block beside the bowl
        block, tcp = carried(np.array([0.30, 0.15, 0.025]))
        batch, options = rollout(block, tcp), {"ik_error_m": 0.02}
    elif case == "never closed near it":
        batch = rollout(np.tile(BLOCK, (T, 1)), np.tile(BLOCK + [0.0, 0.0, 0.2], (T, 1)))
    elif case == "closed but never lifted":
        batch = rollout(np.tile(BLOCK, (T, 1)), ramp(BLOCK, ON_BOWL, 10, 28))
    elif case == "slipped while carried":
        fallen = block.copy()
        fallen[22:] = fallen[21] * [1, 1, 0] + [0.0, 0.0, 0.025]  # drops out of the hand at frame 22
        batch = rollout(fallen, tcp)
    elif case == "placed beside the bowl":
        block, tcp = carried(np.array([0.30, 0.15, 0.025]))
        batch = rollout(block, tcp)
    else:
        batch = rollout(block, tcp, mug_force=50.0)
    assert classify_execution(task, batch, GRIPPER, **options) == expected


def test_counts_cover_every_category_and_runs_without_a_trajectory():
    counts = count_categories(["success", "dropped", "success"], runs_without_trajectory=2)
    assert set(counts) == {*CATEGORIES, "no_trajectory"}
    assert counts["success"] == 2 and counts["dropped"] == 1 and counts["no_trajectory"] == 2 and counts["unstable"] == 0
    with pytest.raises(ValueError, match="unknown"):
        count_categories(["flew away"])
