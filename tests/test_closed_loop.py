"""Closed-loop episodes in the real twin on a tiny clock: the cloud each step, inverse
kinematics, the twin advanced piece by piece, the verdict and the cost."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from caster_core.closed_loop import run_policy
from caster_core.errors import BadInputError
from caster_core.geometry import pose_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.policy import PolicyObservation, PolicyStep
from caster_core.specs import ClockSpec
from caster_core.testing.contracts.policy import demonstrations
from caster_core.testing.fakes.policy import FAKE_POLICY

FRAMES = 17


class _ReachDownPolicy:
    """Test double: moves the TCP 1 mm down per frame from wherever it is told it is, closes
    the gripper from the second step, and says done at its ``done_at``-th step; records what
    it saw."""

    def __init__(self, done_at: int | None = None) -> None:
        self.done_at = done_at
        self.seen: list[PolicyObservation] = []

    def reset(self, task_prompt: str, seed: int, skills: Sequence[str] = ()) -> None:
        self.seen = []

    def act(self, observation: PolicyObservation) -> PolicyStep:
        self.seen.append(observation)
        X = np.repeat(np.asarray(observation.tcp_W)[None], 12, axis=0)
        X[:, 2, 3] -= 0.001 * np.arange(1, 13)
        grip = np.full(12, 1.0 if len(self.seen) > 1 else 0.0)
        return PolicyStep(X, grip, done=self.done_at is not None and len(self.seen) >= self.done_at)


@pytest.fixture(scope="module")
def tiny_task(twin_registry):  # noqa: ANN001, ANN201 - a Registry; a TaskSpec
    if "mug_tree" not in twin_registry.names("domain"):
        pytest.skip("needs the mug_tree domain (caster-tasks)")
    domain = twin_registry.create("domain", "mug_tree")
    task = domain.task(5000, "sc", domain.trial_goal(5000, "sc"))
    return task.model_copy(update={"clock": ClockSpec(num_frames=FRAMES, fps=24.0)})


@pytest.fixture(scope="module")
def twin(twin_registry):  # noqa: ANN001, ANN201
    return twin_registry.create("simulator", "mujoco", {"num_threads": 1})


def test_an_episode_steps_the_twin_and_counts_its_cost(tiny_task, twin) -> None:
    policy = _ReachDownPolicy()
    episode = run_policy(tiny_task, twin, policy, control_every_frames=8, seed=3)
    report = episode.report
    assert report["cost"]["control_steps"] == 3  # frames 0, 8, 16
    assert [round(o.time_s * 24) for o in policy.seen] == [0, 8, 16]
    assert all(report["cost"][k] >= 0 for k in ("render_s", "policy_s", "ik_s", "physics_s")) and report["cost"]["render_s"] > 0
    first = policy.seen[0]
    assert first.points_W.dtype == np.float32 and 1000 < first.num_points <= 8192  # the scene, cropped, no table
    assert first.points_W[:, 2].min() >= 0.005
    kinematics = RobotKinematics.load("panda")
    assert np.allclose(first.tcp_W, pose_to_matrix(kinematics.tcp_pose(kinematics.home)))  # at home, the base at W's origin
    assert episode.joint_targets.shape == (FRAMES, 7) and episode.gripper_targets.tolist() == [0.0] * 8 + [1.0] * 9
    assert episode.rollout.object_poses.shape[:2] == (1, FRAMES)
    # the TCP went down as told, and the next observation knew where it was
    assert policy.seen[1].tcp_W[2, 3] < first.tcp_W[2, 3] - 0.004
    assert report["success"] is False and report["partial"] == 0.0 and len(report["parts"]) == 2
    assert report["done_frame"] is None and report["ik_misses"] == 0 and report["skills_run"] == []
    # the pieces are one rollout of the targets sent, from the start
    twin.load(tiny_task.scene)
    whole = twin.rollout(episode.joint_targets[None], episode.gripper_targets[None], 24.0)
    assert np.array_equal(whole.ee_poses, episode.rollout.ee_poses)
    # and the episode is deterministic
    again = run_policy(tiny_task, twin, _ReachDownPolicy(), control_every_frames=8, seed=3)
    assert np.array_equal(again.joint_targets, episode.joint_targets)


def test_done_holds_the_last_command_for_the_rest_of_the_clock(tiny_task, twin) -> None:
    policy = _ReachDownPolicy(done_at=1)
    episode = run_policy(tiny_task, twin, policy, control_every_frames=5)
    assert episode.report["cost"]["control_steps"] == 1 and len(policy.seen) == 1
    assert episode.report["done_frame"] == 5
    assert np.array_equal(episode.joint_targets[5:], np.repeat(episode.joint_targets[4:5], FRAMES - 5, axis=0))
    assert episode.rollout.object_poses.shape[1] == FRAMES


def test_a_learned_policy_runs_and_bad_set_ups_are_clear_errors(tiny_task, twin, twin_registry, tmp_path) -> None:
    policy = FAKE_POLICY.create()
    policy.fit(demonstrations(), 0, tmp_path)
    episode = run_policy(tiny_task, twin, policy, control_every_frames=8, video=tmp_path / "episode.mp4")
    assert episode.report["cost"]["control_steps"] >= 1 and (tmp_path / "episode.mp4").stat().st_size > 0
    with pytest.raises(BadInputError, match="control_every_frames"):
        run_policy(tiny_task, twin, policy, control_every_frames=0)
    fake_twin = twin_registry.create("simulator", "fake_simulator")
    with pytest.raises(BadInputError, match="joints"):
        run_policy(tiny_task, fake_twin, policy)

    class NoAdvance:
        pass

    with pytest.raises(BadInputError, match="closed_loop"):
        run_policy(tiny_task, NoAdvance(), policy)
