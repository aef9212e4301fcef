"""Configs and specs of the FeatureExtractors ``caster`` and ``mimic`` and the RelationProposer
``task``. Light: imports neither the implementations nor anything beyond pydantic and the core.

Pipeline stage blocks::

    feature_extractor: {plugin: caster, temperature_m2: 0.0025, rotation_scale_m: 0.05}
    feature_extractor: {plugin: mimic}
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = [
    "DEFAULT_ROTATION_SCALE_M",
    "CasterFeaturesConfig",
    "MimicFeaturesConfig",
    "TaskRelationsConfig",
    "CASTER",
    "MIMIC",
    "TASK",
]

INSTALL_HINT = "pip install -e plugins/caster-features"

DEFAULT_ROTATION_SCALE_M = 0.05
"""Default length (m) the 9 relative-rotation-matrix entries are multiplied by: a rotation by
``theta`` then costs ``2 sqrt(2) * 0.05 * sin(theta / 2)`` m, the RMS displacement of the
surface points of a sphere of radius ``sqrt(3) * 0.05 = 8.7`` cm rotated by ``theta``."""

Dimension = Literal["x", "y", "z", "rotation"]


class CasterFeaturesConfig(PluginConfig):
    """Where the relations come from, which tracked frames count, how disagreement is weighted
    and how rotation is scaled into metres."""

    relation_proposer: str = Field(
        default="task",
        min_length=1,
        description="Name of the RelationProposer plugin that says which relations matter (built through the registry).",
    )
    relation_proposer_config: dict[str, Any] = Field(
        default_factory=dict, description="Config of that RelationProposer; empty = its defaults."
    )
    min_confidence: float = Field(
        default=0.5,
        ge=0.0,
        le=1.0,
        description="A tracked frame counts only when visible with at least this confidence (unitless, in [0, 1]).",
    )
    temperature_m2: float = Field(
        default=0.0025,
        gt=0.0,
        description=(
            "Temperature of the weights w_t = exp(-d_t / temperature_m2), d_t the mean squared feature distance "
            "of the videos from the reference at frame t (m^2); 0.0025 m^2 = (5 cm)^2 gives w = 1/e at 5 cm RMS disagreement."
        ),
    )
    rotation_scale_m: float = Field(
        default=DEFAULT_ROTATION_SCALE_M,
        gt=0.0,
        description="Length (m) the 9 entries of a relative rotation matrix are multiplied by, so rotation features are in metres.",
    )


class MimicFeaturesConfig(PluginConfig):
    """How ``mimic`` scales rotation into metres."""

    rotation_scale_m: float = Field(
        default=DEFAULT_ROTATION_SCALE_M,
        gt=0.0,
        description="Length (m) the 9 entries of the target's rotation matrix are multiplied by, so rotation features are in metres.",
    )


class TaskRelationsConfig(PluginConfig):
    """What ``task`` proposes when the task file lists no relations."""

    default_dimensions: tuple[Dimension, ...] = Field(
        default=("x", "y", "z", "rotation"),
        min_length=1,
        description="Dimensions of the relations proposed for a task without `relations`: each target relative to the first context object.",
    )

    @field_validator("default_dimensions")
    @classmethod
    def _unique(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(value)) != len(value):
            raise ValueError(f"dimensions must not repeat, got {list(value)}")
        return value


CASTER = PluginSpec(
    kind=Kind.FEATURE_EXTRACTOR,
    name="caster",
    factory="caster_features.caster:CasterFeatureExtractor",
    config=CasterFeaturesConfig,
    summary="Relations across videos: median position, chordal-mean rotation, weights exp(-disagreement / temperature).",
    install_hint=INSTALL_HINT,
)
"""The method's FeatureExtractor."""

MIMIC = PluginSpec(
    kind=Kind.FEATURE_EXTRACTOR,
    name="mimic",
    factory="caster_features.mimic:MimicFeatureExtractor",
    config=MimicFeaturesConfig,
    summary="One video's target pose in W at every frame (xyz + scaled rotation matrix), uniform weights (the Mimic baseline).",
    capabilities=frozenset({"single_video"}),
    install_hint=INSTALL_HINT,
)
"""The Mimic baseline's FeatureExtractor; capability ``single_video``: fit it once per video."""

TASK = PluginSpec(
    kind=Kind.RELATION_PROPOSER,
    name="task",
    factory="caster_features.relations:TaskRelationProposer",
    config=TaskRelationsConfig,
    summary="The task file's relations; without any, each target relative to the first context object (or W), all dimensions.",
    install_hint=INSTALL_HINT,
)
"""The RelationProposer that reads the task file."""
