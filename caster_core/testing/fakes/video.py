"""A fake VideoGenerator: the task's first target as a coloured square moving along a known path."""

from __future__ import annotations

import math
import time
from typing import Annotated

from pydantic import Field

from caster_core.errors import BadInputError
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig, TaskSpec
from caster_core.testing.synthetic import SQUARE_RGB, render_square_video, task_path
from caster_core.types import Observation, Video

Channel = Annotated[int, Field(ge=0, le=255)]


class FakeVideoGeneratorConfig(PluginConfig):
    square_px: int = Field(default=6, ge=1, description="Side of the drawn square (px).")
    square_rgb: tuple[Channel, Channel, Channel] = Field(
        default=SQUARE_RGB, description="Colour of the square, RGB 0-255."
    )
    delay_s: float = Field(
        default=0.0, ge=0, description="Seconds to sleep per video, to stand in for a slow model (s)."
    )


class FakeVideoGenerator:
    """Draws, on ``observation.rgb``, a square following the task's first target from its scene
    position to the first context object's, lifted in the middle; the seed sets the lift
    height and the timing (:func:`caster_core.testing.synthetic.lifted_path`).

    Depth is the observation's with the square's camera depth (m) where it is drawn. The
    provenance holds ``generator``, ``seed`` and the ground truth ``path_W`` (T lists of
    x, y, z in ``W``, metres). Same arguments -> same video.
    """

    def __init__(self, config: FakeVideoGeneratorConfig) -> None:
        self.config = config

    def generate(self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float) -> Video:
        if int(num_frames) != num_frames or num_frames < 1:
            raise BadInputError(f"num_frames must be a positive integer, got {num_frames}")
        if not (math.isfinite(fps) and fps > 0):
            raise BadInputError(f"fps must be positive and finite, got {fps}")
        if int(seed) != seed or seed < 0:
            raise BadInputError(f"seed must be a non-negative integer, got {seed}")
        if self.config.delay_s:
            time.sleep(self.config.delay_s)
        path = task_path(task, int(num_frames), int(seed))
        provenance = {
            "generator": FAKE_VIDEO_GENERATOR.name,
            "seed": int(seed),
            "target": task.targets[0],
            "square_px": self.config.square_px,
            "path_W": [[float(c) for c in point] for point in path],
        }
        return render_square_video(observation, path, float(fps), self.config.square_px, self.config.square_rgb, provenance)


FAKE_VIDEO_GENERATOR = PluginSpec(
    kind=Kind.VIDEO_GENERATOR,
    name="fake_video",
    factory=FakeVideoGenerator,
    config=FakeVideoGeneratorConfig,
    summary="Test fake: a coloured square moving the first target along a known, seeded world path.",
)
