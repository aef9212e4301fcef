"""Checks for Validators, on synthetic videos made in code (:mod:`caster_core.testing.synthetic`)."""

from __future__ import annotations

import math

import numpy as np

from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.synthetic import square_scene
from caster_core.types import Verdict, Video


def _videos() -> tuple[tuple[str, Video], ...]:
    """A moving square with depth, the same frames without depth, a still video, one frame."""
    case = square_scene(seed=1)
    moving = case.video
    still = np.repeat(case.observation.rgb[None], 6, axis=0)
    return (
        ("moving square", moving),
        ("moving square without depth", Video(frames=moving.frames, fps=moving.fps)),
        ("still scene", Video(frames=still, fps=moving.fps)),
        ("single frame", Video(frames=moving.frames[:1], fps=moving.fps)),
    )


@contract(Kind.VALIDATOR)
def returns_verdict_in_range(ctx: CheckContext) -> None:
    """validate returns a Verdict: finite score in [0, 1], bool passed, reasons as strings."""
    validator = ctx.build()
    case = square_scene(seed=1)
    for what, video in _videos():
        verdict = validator.validate(video, case.task, case.observation)
        require(isinstance(verdict, Verdict), f"{what}: validate returned a {type(verdict).__name__}, not a Verdict")
        score = verdict.score
        require(isinstance(score, (int, float)) and math.isfinite(score) and 0.0 <= score <= 1.0,
                f"{what}: score {score!r} is not a finite number in [0, 1]")
        require(isinstance(verdict.passed, (bool, np.bool_)), f"{what}: passed is a {type(verdict.passed).__name__}, not a bool")
        require(all(isinstance(r, str) for r in verdict.reasons), f"{what}: reasons must be strings, got {verdict.reasons!r}")


@contract(Kind.VALIDATOR)
def deterministic(ctx: CheckContext) -> None:
    """The same video gives the same verdict twice, and from a fresh instance."""
    first, second = ctx.build(), ctx.build()
    case = square_scene(seed=1)
    for what, video in _videos():
        a = first.validate(video, case.task, case.observation)
        b = first.validate(video, case.task, case.observation)
        c = second.validate(video, case.task, case.observation)
        require(a == b, f"{what}: two calls gave {a!r} then {b!r}")
        require(a == c, f"{what}: a fresh instance gave {c!r}, the first gave {a!r}")
