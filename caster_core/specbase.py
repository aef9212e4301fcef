"""The base of every spec model and the small field types the spec modules share.

Kept apart from :mod:`caster_core.specs` so that :mod:`caster_core.scene` (the scene format)
and :mod:`caster_core.specs` (tasks, pipelines, plugin configs) can both build on it.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

FORMAT_VERSION = 1

Vec3 = Annotated[tuple[float, float, float], Field(description="x, y, z")]
Pose7 = Annotated[
    tuple[float, float, float, float, float, float, float],
    Field(description="[x, y, z, qw, qx, qy, qz]: position (m) and scalar-first unit quaternion"),
]
RGBA = Annotated[
    tuple[float, float, float, float],
    Field(description="Red, green, blue, alpha, each in [0, 1]."),
]
IDENTITY_POSE7 = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


class StrictModel(BaseModel):
    """Base of every spec: unknown fields are errors, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        undocumented = [name for name, f in cls.model_fields.items() if not f.description]
        if undocumented:
            raise TypeError(f"{cls.__qualname__}: every field needs a description; missing: {undocumented}")
