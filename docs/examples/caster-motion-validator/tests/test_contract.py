"""The contract suite of caster-core, one pytest test per check, plus the validator's own logic."""

import numpy as np

from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fixtures import tiny_observation, tiny_task
from caster_core.types import Video
from caster_motion_validator.specs import MOTION


@parametrize_with_contracts(MOTION)
def test_contract(contract):
    contract()


def test_a_still_video_fails_and_a_moving_one_passes():
    validator = MOTION.create({"min_score": 0.5})
    still = np.full((10, 48, 64, 3), 128, dtype=np.uint8)
    moving = still.copy()
    for t in range(10):
        moving[t, 20:28, 4 * t : 4 * t + 8] = 255  # an 8 px square sliding right
    task, observation = tiny_task(), tiny_observation()  # 64 x 48, the size of the frames
    assert not validator.validate(Video(still, fps=24.0), task, observation).passed
    verdict = validator.validate(Video(moving, fps=24.0), task, observation)
    assert verdict.passed and verdict.score == 1.0
