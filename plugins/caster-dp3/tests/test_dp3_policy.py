"""``dp3_policy`` (DP3-LONG): the contracts on the tiny config, what an example holds, resume,
and the saved file's config check. Everything needs torch and skips without the extra."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import BadInputError, ConfigError
from caster_core.policy import PolicyObservation
from caster_core.skills import poses_from_actions
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.contracts.policy import PROMPT, demonstrations, observations
from caster_dp3.specs import DP3_POLICY, POLICY_CHECK_CONFIG

torch = pytest.importorskip("torch", reason="needs caster-dp3[models]: the full set-up (requirements/full.txt)")

TINY = {**POLICY_CHECK_CONFIG, "iterations": 6, "checkpoint_every": 3, "progress_every": 3}


@pytest.mark.slow  # two fits of the tiny config: 10-40 s on 2 shared cores; `caster plugins check dp3_policy` runs it in CI
@parametrize_with_contracts(DP3_POLICY)
def test_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def test_an_example_is_the_cloud_then_the_commanded_frames_after_it() -> None:
    from caster_core.skill_data import commanded_tcp
    from caster_dp3.policy_training import policy_examples

    config = DP3_POLICY.validate_config({**TINY, "proprioception": True})
    demo = demonstrations()[0]
    X_WT = commanded_tcp(demo)
    (whole,) = policy_examples(demo, config, 0, X_WT)
    frames = demo.cameras[0].frame_indices
    assert len(whole) == len(frames)
    k = 10
    f = int(frames[k])
    poses, grip = poses_from_actions(whole[k].rows)
    assert np.allclose(poses[:, :3], X_WT[f + 1:f + 1 + config.horizon, :3, 3])
    assert np.allclose(grip, demo.gripper_targets[f + 1:f + 1 + config.horizon])
    assert np.allclose(poses_from_actions(whole[k].start)[0][:3], X_WT[f, :3, 3])  # proprioception: where it is
    progress = [e.progress for e in whole]
    assert progress[0] == 0.0 and progress[-1] == 1.0 and np.all(np.diff(progress) >= 0)
    # a span: frames inside it only, rows held at its last frame, progress over it
    (span,) = policy_examples(demo, config, 0, X_WT, [(40, 80)])
    assert len(span) == int(((frames >= 40) & (frames < 80)).sum())
    last = poses_from_actions(span[-1].rows)[0][:, :3]
    assert np.allclose(last[-1], X_WT[79, :3, 3])
    blind = DP3_POLICY.validate_config(TINY)
    assert not policy_examples(demo, blind, 0, X_WT)[0][k].start.any()  # no proprioception: zeros


def test_an_interrupted_fit_resumes_to_the_same_policy(tmp_path: Path) -> None:
    demos = demonstrations()
    whole = DP3_POLICY.create(TINY)
    whole.fit(demos, 0, tmp_path / "whole")

    class Stop(Exception):
        pass

    def stop_at_three(report) -> None:  # noqa: ANN001 - a progress report
        if report["iteration"] == 3:
            raise Stop

    broken = DP3_POLICY.create(TINY)
    with pytest.raises(Stop):
        broken.fit(demos, 0, tmp_path / "resumed", stop_at_three)
    resumed = DP3_POLICY.create(TINY)
    resumed.fit(demos, 0, tmp_path / "resumed")
    for a, b in ((whole, resumed),):
        a.reset(PROMPT, 4)
        b.reset(PROMPT, 4)
        for observation in observations():
            x, y = a.act(observation), b.act(observation)
            assert np.array_equal(x.X_WT, y.X_WT) and np.array_equal(x.grip, y.grip)


def test_the_saved_file_names_its_config_and_proprioception_needs_the_robot(tmp_path: Path) -> None:
    policy = DP3_POLICY.create({**TINY, "iterations": 2, "proprioception": True})
    policy.fit(demonstrations(), 0, tmp_path / "fit")
    policy.save(tmp_path / "policy.bin")
    other = DP3_POLICY.create({**TINY, "iterations": 2, "horizon": 6, "proprioception": True})
    with pytest.raises(ConfigError, match="horizon"):
        other.load(tmp_path / "policy.bin")
    policy.reset(PROMPT, 0)
    bare = PolicyObservation(observations()[0].points_W)
    with pytest.raises(BadInputError, match="proprioception"):
        policy.act(bare)
    outside = PolicyObservation(np.full((5, 3), 3.0, np.float32), tcp_W=np.eye(4), grip=0.0)
    with pytest.raises(BadInputError, match="workspace"):
        policy.act(outside)
