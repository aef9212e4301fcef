"""The `motion` validator: a video that barely moves cannot show the task being done."""

from __future__ import annotations

import numpy as np

from caster_core.errors import BadInputError
from caster_core.specs import TaskSpec
from caster_core.types import Observation, Verdict, Video
from caster_motion_validator.specs import MotionConfig


class MotionValidator:
    """Score = share of the ``T - 1`` frame steps in which at least ``min_changed_fraction`` of
    the pixels change by ``pixel_threshold`` levels or more. Neither the task nor the
    observation is used.
    Deterministic: the same video gives the same verdict."""

    def __init__(self, config: MotionConfig) -> None:
        self.config = config

    def moving_steps(self, video: Video) -> np.ndarray:
        """``bool (T - 1,)``: whether each step from frame t to frame t + 1 shows motion."""
        frames = video.frames
        moving = np.zeros(video.num_frames - 1, dtype=bool)
        for t in range(moving.size):  # one step at a time keeps memory at one frame
            change = np.abs(frames[t + 1].astype(np.int16) - frames[t].astype(np.int16)).max(axis=-1)
            moving[t] = np.mean(change >= self.config.pixel_threshold) >= self.config.min_changed_fraction
        return moving

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        if not isinstance(video, Video):
            raise BadInputError(f"expected a caster_core.types.Video, got {type(video).__name__}")
        moving = self.moving_steps(video)
        if moving.size == 0:
            return Verdict(score=0.0, passed=False, reasons=("a video of one frame shows no motion",))
        score = float(moving.mean())
        passed = score >= self.config.min_score
        return Verdict(
            score=score,
            passed=passed,
            reasons=(
                f"{int(moving.sum())} of {moving.size} frame steps show motion",
                f"score {score:.3f} {'>=' if passed else '<'} min_score {self.config.min_score}",
            ),
        )
