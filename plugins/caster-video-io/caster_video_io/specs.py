"""The ``files`` VideoGenerator's config and spec. Light: imports no OpenCV and no generator code.

Pipeline stage block::

    video_generator: {plugin: files, pattern: "videos/seed_{seed:03d}.mp4"}
"""

from __future__ import annotations

import string
from pathlib import Path

from pydantic import Field, field_validator, model_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig
from caster_core.standardize import SpaceMode, TimeMode

__all__ = ["FilesConfig", "FILES", "pattern_fields"]


def pattern_fields(pattern: str) -> list[str]:
    """The replacement-field names of a ``str.format`` pattern (``"a_{seed:03d}"`` -> ``["seed"]``)."""
    return [name for _, name, _, _ in string.Formatter().parse(pattern) if name is not None]


class FilesConfig(PluginConfig):
    """Where the videos are: ``paths`` (seed i -> ``paths[i]``) or a ``pattern``; exactly one."""

    paths: tuple[Path, ...] | None = Field(
        default=None,
        min_length=1,
        description=(
            "One video per seed: seed i reads paths[i]. Each is an mp4 (or any file OpenCV decodes) "
            "or a folder of png/jpg frames. Relative paths are resolved against the current "
            "directory (a pipeline spec's loader resolves them against the spec's folder)."
        ),
    )
    pattern: Path | None = Field(
        default=None,
        description=(
            "Path of seed N's video as a Python format string with the field {seed}, e.g. "
            "'videos/seed_{seed:03d}.mp4' (seed 7 -> videos/seed_007.mp4); the path may name a "
            "video file or a frame folder. Resolved like paths."
        ),
    )
    frames_fps: float = Field(
        default=24.0, gt=0, description="Frame rate (frames/s) of frame folders, which carry none of their own."
    )
    time_mode: TimeMode = Field(
        default="stretch",
        description=(
            "How a source clip meets the pipeline clock: 'stretch' maps the whole clip onto the "
            "requested duration (first frame to first, last to last); 'real_time' shows the source "
            "at t = i / fps, holding the last frame past its end."
        ),
    )
    space_mode: SpaceMode = Field(
        default="stretch",
        description=(
            "How a source of another size meets the observation's: 'stretch' resizes the whole frame "
            "(each axis by its own factor), as an image-to-video model resizes the picture it starts "
            "from; 'crop' takes the largest centred window of the observation's aspect first."
        ),
    )

    @field_validator("pattern")
    @classmethod
    def _pattern_uses_seed(cls, value: Path | None) -> Path | None:
        if value is None:
            return None
        pattern = str(value)
        example = "write e.g. 'videos/seed_{seed:03d}.mp4'"
        try:
            fields = pattern_fields(pattern)
        except ValueError as exc:
            raise ValueError(f"pattern {pattern!r} is not a valid format string ({exc}); {example}") from None
        if not fields or any(name != "seed" for name in fields):
            raise ValueError(f"pattern {pattern!r} must use the field {{seed}} and no other; {example}")
        try:
            pattern.format(seed=0)
        except (ValueError, KeyError, IndexError, AttributeError, TypeError) as exc:
            raise ValueError(f"pattern {pattern!r} is not a valid format string ({exc}); {example}") from None
        return value

    @model_validator(mode="after")
    def _exactly_one_source(self) -> FilesConfig:
        if (self.paths is None) == (self.pattern is None):
            given = "both" if self.paths is not None else "neither"
            raise ValueError(f"give exactly one of 'paths' (a list, seed i -> paths[i]) or 'pattern'; got {given}")
        return self


FILES = PluginSpec(
    kind=Kind.VIDEO_GENERATOR,
    name="files",
    factory="caster_video_io.files:FilesVideoGenerator",
    config=FilesConfig,
    summary="Reads videos you already have (mp4 files or frame folders), one per seed.",
    install_hint="pip install -e plugins/caster-video-io",
    check_config="caster_video_io.fixtures:write_check_videos",
)
