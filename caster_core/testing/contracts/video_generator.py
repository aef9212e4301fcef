"""Checks for VideoGenerators.

Every check uses :func:`~caster_core.testing.fixtures.tiny_task` and
:func:`~caster_core.testing.fixtures.tiny_observation`, and only seeds 0 and 1, so a generator
that reads prepared files (its ``check_config`` writes them) needs videos for those two seeds.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from caster_core.errors import BadInputError
from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.fixtures import tiny_observation, tiny_task
from caster_core.types import Video

SEEDS = (0, 1)
"""The seeds the checks ask for."""

REQUESTS = ((9, 12.0, (64, 48)), (16, 24.0, (48, 64)))
"""``(num_frames, fps, observation (width, height))`` the shape check asks for: landscape, then
portrait, so a generator cannot hard-code one size."""


def _generate(generator: Any, seed: int = 0, num_frames: int = 9, fps: float = 12.0) -> Video:
    video = generator.generate(tiny_task(), tiny_observation(), seed, num_frames, fps)
    require(isinstance(video, Video), f"generate returned a {type(video).__name__}, not a caster_core.types.Video")
    return video


def _provenance_json(video: Video, strict: bool = True) -> str:
    """Provenance as canonical JSON; ``strict=False`` writes non-JSON values by ``repr``."""
    if strict:
        return json.dumps(dict(video.provenance), sort_keys=True, allow_nan=False)
    return json.dumps(dict(video.provenance), sort_keys=True, default=repr)


@contract(Kind.VIDEO_GENERATOR)
def output_matches_request(ctx: CheckContext) -> None:
    """The video has exactly num_frames uint8 frames at fps, the observation's size."""
    generator = ctx.build()
    for num_frames, fps, (width, height) in REQUESTS:
        observation = tiny_observation(width=width, height=height)
        video = generator.generate(tiny_task(), observation, 0, num_frames, fps)
        require(isinstance(video, Video), f"generate returned a {type(video).__name__}, not a Video")
        expected = (num_frames, height, width, 3)
        require(
            video.frames.shape == expected,
            f"asked for {num_frames} frames of {width}x{height}: frames are {video.frames.shape}, expected {expected}",
        )
        require(video.frames.dtype == np.uint8, f"frames are {video.frames.dtype}, expected uint8")
        require(math.isclose(video.fps, fps, rel_tol=1e-9), f"asked for {fps} fps, the video says {video.fps}")


@contract(Kind.VIDEO_GENERATOR)
def deterministic_per_seed(ctx: CheckContext) -> None:
    """The same seed twice gives identical frames, depth and provenance, whatever ran between."""
    generator = ctx.build()
    first = _generate(generator, seed=0)
    _generate(generator, seed=1)
    again = _generate(generator, seed=0)
    require(np.array_equal(first.frames, again.frames), "seed 0 gave different frames the second time")
    require((first.depth is None) == (again.depth is None), "seed 0 gave depth once and not the other time")
    if first.depth is not None and again.depth is not None:
        require(np.array_equal(first.depth, again.depth, equal_nan=True), "seed 0 gave different depth the second time")
    require(first.fps == again.fps, f"seed 0 gave {first.fps} fps, then {again.fps}")
    same = _provenance_json(first, strict=False) == _provenance_json(again, strict=False)
    require(same, f"seed 0 gave different provenance: {dict(first.provenance)} then {dict(again.provenance)}")


@contract(Kind.VIDEO_GENERATOR)
def provenance_names_generator(ctx: CheckContext) -> None:
    """Provenance is strict JSON (no NaN, no numpy values) and its 'generator' is the plugin name."""
    video = _generate(ctx.build(), seed=1)
    try:
        text = _provenance_json(video)
    except (TypeError, ValueError) as exc:
        raise AssertionError(f"provenance is not JSON-serializable: {exc}") from None
    require(isinstance(json.loads(text), dict), "provenance must be a mapping")
    name = video.provenance.get("generator")
    require(
        name == ctx.spec.name,
        f"provenance['generator'] must be the plugin name {ctx.spec.name!r}, got {name!r}",
    )


@contract(Kind.VIDEO_GENERATOR)
def depth_is_valid_when_present(ctx: CheckContext) -> None:
    """Depth, when given, is float32 (T, H, W) like the frames, finite and >= 0 metres."""
    generator = ctx.build()
    for seed in SEEDS:
        video = _generate(generator, seed=seed)
        if video.depth is None:
            continue
        depth = video.depth
        require(depth.dtype == np.float32, f"seed {seed}: depth is {depth.dtype}, expected float32")
        require(
            depth.shape == video.frames.shape[:3],
            f"seed {seed}: depth is {depth.shape}, the frames are {video.frames.shape[:3]}",
        )
        require(bool(np.all(np.isfinite(depth))), f"seed {seed}: depth has non-finite values (use 0 for unknown)")
        require(bool(np.all(depth >= 0)), f"seed {seed}: depth has negative values (min {float(depth.min())})")


@contract(Kind.VIDEO_GENERATOR)
def rejects_bad_requests(ctx: CheckContext) -> None:
    """num_frames < 1 or fps <= 0 raises BadInputError."""
    generator = ctx.build()
    for num_frames, fps in ((0, 24.0), (-4, 24.0), (9, 0.0), (9, -24.0), (9, float("nan"))):
        try:
            generator.generate(tiny_task(), tiny_observation(), 0, num_frames, fps)
        except BadInputError:
            continue
        except Exception as exc:  # noqa: BLE001 - the wrong kind of error is the finding
            raise AssertionError(
                f"num_frames={num_frames}, fps={fps} raised {type(exc).__name__}: {exc}, expected BadInputError"
            ) from None
        raise AssertionError(f"num_frames={num_frames}, fps={fps} was accepted, expected BadInputError")


@contract(Kind.VIDEO_GENERATOR, requires={"ground_truth"})
def ground_truth_matches_video(ctx: CheckContext) -> None:
    """generate_with_truth returns the Video generate returns and a GroundTruth on the same
    clock; neither the Video nor its provenance holds the truth."""
    from caster_core.types import GroundTruth

    generator = ctx.build()
    result = generator.generate_with_truth(tiny_task(), tiny_observation(), 1, 9, 12.0)
    require(isinstance(result, tuple) and len(result) == 2, "generate_with_truth must return (Video, GroundTruth)")
    video, truth = result
    require(isinstance(video, Video), f"generate_with_truth returned a {type(video).__name__}, not a Video")
    require(isinstance(truth, GroundTruth), f"generate_with_truth returned a {type(truth).__name__}, not a GroundTruth")
    plain = _generate(generator, seed=1)
    require(np.array_equal(video.frames, plain.frames), "generate_with_truth's frames differ from generate's for the same seed")
    require(truth.num_frames == 9, f"the truth has {truth.num_frames} frames, the video 9")
    leaked = sorted({"truth", "ground_truth", "object_poses", "hand_poses", "error_flags", "wrong_goal"} & set(video.provenance))
    require(not leaked, f"the Video's provenance carries ground truth: {leaked}")
