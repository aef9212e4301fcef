"""A fake Validator: judges a video by whether a coloured square is seen and moves."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig, TaskSpec
from caster_core.testing.synthetic import SQUARE_RGB, square_masks
from caster_core.types import Observation, Verdict, Video

Channel = Annotated[int, Field(ge=0, le=255)]


class FakeValidatorConfig(PluginConfig):
    threshold: float = Field(default=0.5, ge=0, le=1, description="Smallest score that passes.")
    square_rgb: tuple[Channel, Channel, Channel] = Field(
        default=SQUARE_RGB, description="Colour of the square to look for, RGB 0-255."
    )
    tolerance: int = Field(default=30, ge=0, le=255, description="Largest per-channel difference still counted as the square's colour.")
    min_pixels: int = Field(default=2, ge=1, description="Pixels of the colour a frame needs for the square to count as seen.")
    min_travel_px: float = Field(
        default=4.0, gt=0, description="Image distance (px) the square must travel from where it is first seen for full marks."
    )


class FakeValidator:
    """Score = (fraction of frames where the square is seen) x min(1, largest distance (px) of
    its centroid from the first sighting / ``min_travel_px``). Deterministic."""

    def __init__(self, config: FakeValidatorConfig) -> None:
        self.config = config

    def _score(self, video: Video) -> tuple[float, tuple[str, ...]]:
        masks = square_masks(video.frames, self.config.square_rgb, self.config.tolerance)
        counts = masks.sum(axis=(1, 2))
        seen = counts >= self.config.min_pixels
        if not seen.any():
            return 0.0, ("the square is never seen",)
        rows = np.arange(masks.shape[1], dtype=float)
        cols = np.arange(masks.shape[2], dtype=float)
        m = masks[seen]
        n = counts[seen].astype(float)
        # pixel counts per column and per row (exact integers, as float sums of the mask would be)
        centroids = np.stack([(m.sum(axis=1).astype(float) @ cols) / n, (m.sum(axis=2).astype(float) @ rows) / n], axis=-1)
        travel = float(np.max(np.hypot(*(centroids - centroids[0]).T)))
        seen_fraction = float(seen.mean())
        score = seen_fraction * min(1.0, travel / self.config.min_travel_px)
        return score, (f"square seen in {seen_fraction:.0%} of frames", f"it travels {travel:.1f} px")

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        score, reasons = self._score(video)
        return Verdict(score=score, passed=score >= self.config.threshold, reasons=reasons)


FAKE_VALIDATOR = PluginSpec(
    kind=Kind.VALIDATOR,
    name="fake_validator",
    factory=FakeValidator,
    config=FakeValidatorConfig,
    summary="Test fake: scores a video by how often a coloured square is seen and how far it moves.",
)
