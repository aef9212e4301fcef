"""The `motion` validator's config and spec. Light: imports no implementation code."""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig


class MotionConfig(PluginConfig):
    """Settings of the motion validator."""

    pixel_threshold: int = Field(
        default=12, ge=1, le=255,
        description=(
            "Smallest change of a pixel between two consecutive frames, in 8-bit intensity "
            "levels (the largest over R, G and B), that counts as a change. Smaller changes "
            "are treated as noise, such as compression artefacts."
        ),
    )
    min_changed_fraction: float = Field(
        default=0.002, gt=0, le=1,
        description="Share of the pixels that must change between two consecutive frames for that step to count as motion.",
    )
    min_score: float = Field(
        default=0.25, ge=0, le=1,
        description="A video passes when its score (the share of its frame steps that show motion) is at least this.",
    )


MOTION = PluginSpec(
    kind=Kind.VALIDATOR,
    name="motion",
    factory="caster_motion_validator.motion:MotionValidator",
    config=MotionConfig,
    summary="Scores a video by the share of its frame steps that show motion; rejects still videos.",
    install_hint="pip install caster-motion-validator",
)
