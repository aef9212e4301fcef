"""The ``scripted`` VideoGenerator's config, quality profiles and spec. Light: imports no
renderer.

Pipeline stage block::

    video_generator: {plugin: scripted, profile: typical, wrong_goal_rate: 0.2}

Every error knob is ``null`` by default, meaning "the profile's value"; a number overrides it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["KNOBS", "PROFILES", "ScriptedConfig", "SCRIPTED", "check_config"]

KNOBS: dict[str, str] = {
    "path_noise_m": "Standard deviation (m) of smooth position noise on each moving object while it is carried.",
    "orientation_noise_rad": "Standard deviation (rad) of smooth rotation noise on each moving object while it is carried.",
    "timing_jitter_s": "Standard deviation (s) of a smooth, monotone warp of the video clock (the motion runs early or late).",
    "interpenetration_rate": "Probability per video that the moved object ends sunk into its context object (or past a hinge stop).",
    "interpenetration_depth_m": "How deep (m) the object sinks when interpenetration happens.",
    "float_rate": "Probability per video that the object is released in mid-air and floats there to the end.",
    "float_height_m": "Height (m) above its goal at which a floating object stays.",
    "teleport_rate": "Probability per video of a teleport glitch: the carried object jumps away for a few frames, then back.",
    "teleport_distance_m": "Length (m) of the teleport jump.",
    "wrong_goal_rate": "Probability per video that the task is done wrong (the object goes to a wrong place): a semantically failed video.",
    "still_motion_rate": "Probability per video, for each object that should stay still, that it moves anyway.",
    "still_motion_m": "How far (m) such an object slides when it moves.",
    "vanish_rate": "Probability per video that the last moved object vanishes (is not drawn) for a while once it moves.",
    "vanish_duration_s": "How long (s) a vanished object stays away.",
    "morph_rate": "Probability per video that the last moved object turns into something else for a while once it moves (drawn in other colours).",
    "morph_duration_s": "How long (s) a morphed object stays changed.",
}
"""The error knobs and what each does (units in the name: _m metres, _rad radians, _s seconds;
_rate a probability per video)."""

PROFILES: dict[str, dict[str, float]] = {
    "ideal": {**{name: 0.0 for name in KNOBS}, "vanish_duration_s": 1.0, "morph_duration_s": 1.0},
    "good": {
        "path_noise_m": 0.003, "orientation_noise_rad": 0.02, "timing_jitter_s": 0.05,
        "interpenetration_rate": 0.02, "interpenetration_depth_m": 0.01, "float_rate": 0.02, "float_height_m": 0.03,
        "teleport_rate": 0.01, "teleport_distance_m": 0.05, "wrong_goal_rate": 0.05,
        "still_motion_rate": 0.02, "still_motion_m": 0.02,
        "vanish_rate": 0.0, "vanish_duration_s": 1.0, "morph_rate": 0.0, "morph_duration_s": 1.0,
    },
    "typical": {
        "path_noise_m": 0.008, "orientation_noise_rad": 0.06, "timing_jitter_s": 0.15,
        "interpenetration_rate": 0.10, "interpenetration_depth_m": 0.02, "float_rate": 0.10, "float_height_m": 0.05,
        "teleport_rate": 0.05, "teleport_distance_m": 0.08, "wrong_goal_rate": 0.15,
        "still_motion_rate": 0.10, "still_motion_m": 0.04,
        "vanish_rate": 0.0, "vanish_duration_s": 1.0, "morph_rate": 0.0, "morph_duration_s": 1.0,
    },
    "poor": {
        "path_noise_m": 0.02, "orientation_noise_rad": 0.15, "timing_jitter_s": 0.30,
        "interpenetration_rate": 0.30, "interpenetration_depth_m": 0.03, "float_rate": 0.25, "float_height_m": 0.06,
        "teleport_rate": 0.25, "teleport_distance_m": 0.12, "wrong_goal_rate": 0.35,
        "still_motion_rate": 0.30, "still_motion_m": 0.06,
        "vanish_rate": 0.0, "vanish_duration_s": 1.0, "morph_rate": 0.0, "morph_duration_s": 1.0,
    },
}
"""Named quality profiles standing in for video models: ``ideal`` (no errors: the nominal
strategy), ``good``, ``typical`` and ``poor``. No profile vanishes or morphs objects (rates 0):
those knobs are for measuring trackers (``benchmarks/lost_tracking.py``)."""


def _knob(name: str, upper: float | None = None) -> Any:
    return Field(default=None, ge=0.0, le=upper, description=KNOBS[name] + " null = the profile's value.")


class ScriptedConfig(PluginConfig):
    """Profile, error knobs, rendering and depth settings of the scripted generator."""

    profile: Literal["ideal", "good", "typical", "poor"] = Field(
        default="typical", description="Quality profile giving every error knob's default (ideal = no errors)."
    )
    path_noise_m: float | None = _knob("path_noise_m")
    orientation_noise_rad: float | None = _knob("orientation_noise_rad")
    timing_jitter_s: float | None = _knob("timing_jitter_s")
    interpenetration_rate: float | None = _knob("interpenetration_rate", 1.0)
    interpenetration_depth_m: float | None = _knob("interpenetration_depth_m")
    float_rate: float | None = _knob("float_rate", 1.0)
    float_height_m: float | None = _knob("float_height_m")
    teleport_rate: float | None = _knob("teleport_rate", 1.0)
    teleport_distance_m: float | None = _knob("teleport_distance_m")
    wrong_goal_rate: float | None = _knob("wrong_goal_rate", 1.0)
    still_motion_rate: float | None = _knob("still_motion_rate", 1.0)
    still_motion_m: float | None = _knob("still_motion_m")
    vanish_rate: float | None = _knob("vanish_rate", 1.0)
    vanish_duration_s: float | None = _knob("vanish_duration_s")
    morph_rate: float | None = _knob("morph_rate", 1.0)
    morph_duration_s: float | None = _knob("morph_duration_s")
    visibility_truth: bool = Field(
        default=False,
        description="Also record in the ground truth, per object, the frames where it is out of sight (flags occluded:<object>): "
        "an extra segmentation render per frame.",
    )
    occluded_share: float = Field(
        default=0.25, gt=0, le=1, description="With visibility_truth: an object is out of sight where less than this share of its pixels is left uncovered by the hand.",
    )
    hand: bool = Field(default=True, description="Draw a hand-like occluder (palm, fingers, forearm) holding the moved object.")
    texture: bool = Field(
        default=True,
        description="Give untextured objects a fine noise texture (features for trackers); false = plain colours, scene textures removed.",
    )
    simulator: str = Field(default="mujoco", min_length=1, description="Simulator plugin (capability pose_render) that renders the frames.")
    camera: str | None = Field(
        default=None,
        description="Scene camera to render from, at the observation's image size; null = the observation's own pose and intrinsics.",
    )
    depth: Literal["none", "metric", "monocular"] = Field(
        default="none",
        description="Depth attached to the video: none; metric (the true rendered depth, m); monocular (a * depth + b + noise, unknown scale and shift).",
    )
    depth_scale_range: tuple[float, float] = Field(
        default=(0.5, 2.0), description="Monocular depth: the scale a is drawn uniformly from this range (> 0)."
    )
    depth_shift_range_m: tuple[float, float] = Field(
        default=(0.0, 0.5), description="Monocular depth: the shift b (m) is drawn uniformly from this range (>= 0)."
    )
    depth_noise: float = Field(
        default=0.02, ge=0.0,
        description="Monocular depth: relative standard deviation of per-pixel noise (one noise field for the whole clip).",
    )

    def knobs(self) -> dict[str, float]:
        """The effective error knobs: the profile's values with this config's overrides."""
        values = dict(PROFILES[self.profile])
        for name in KNOBS:
            value = getattr(self, name)
            if value is not None:
                values[name] = float(value)
        return values


def check_config(folder: Path) -> dict[str, Any]:
    """Contract-check config: the typical profile with monocular depth (the checks' tiny
    observations keep the renders small)."""
    return {"profile": "typical", "depth": "monocular"}


SCRIPTED = PluginSpec(
    kind=Kind.VIDEO_GENERATOR,
    name="scripted",
    factory="caster_scripted_video.generator:ScriptedVideoGenerator",
    config=ScriptedConfig,
    summary="Scripted human strategies rendered in the twin with a named error model, hand occluder and ground truth.",
    capabilities=frozenset({"ground_truth"}),
    install_hint="pip install -e plugins/caster-scripted-video (and a simulator with pose_render, e.g. plugins/caster-mujoco)",
    check_config="caster_scripted_video.specs:check_config",
)
"""The ``scripted`` video generator."""
