"""Checks for TemporalSegmenters, on tiny demonstrations scripted in code
(:mod:`caster_core.testing.demo_fixtures`)."""

from __future__ import annotations

from collections.abc import Sequence

from caster_core.demos import Demonstration, DemoTruth, SkillSegment
from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.demo_fixtures import tiny_demonstration

BOUNDARY_TOLERANCE_S = 1.0
"""How far (s) a boundary may lie from the fixture's truth."""


def _case(variant: str, fps: float = 24.0, stride: int = 4) -> tuple[Demonstration, DemoTruth]:
    return tiny_demonstration(variant, fps=fps, stride=stride, seed=0)


def _objects(demo: Demonstration, *leave_out: str) -> dict[str, str]:
    """The demo's objects with their descriptions (name -> words), less ``leave_out``."""
    return {name: words for name, words in demo.task.object_descriptions().items() if name not in leave_out}


def _describe(segments: Sequence[SkillSegment]) -> str:
    return "[" + ", ".join(f"{s.key} [{s.start}, {s.end})" for s in segments) + "]"


def _require_well_formed(what: str, segments: object, demo: Demonstration, objects: dict[str, str]) -> tuple[SkillSegment, ...]:
    require(isinstance(segments, tuple), f"{what}: segment returned a {type(segments).__name__}, not a tuple")
    assert isinstance(segments, tuple)
    for k, segment in enumerate(segments):
        require(isinstance(segment, SkillSegment), f"{what}: item {k} is a {type(segment).__name__}, not a SkillSegment")
    T = demo.num_frames
    for k, segment in enumerate(segments):
        require(0 <= segment.start < segment.end <= T,
                f"{what}: segment {k} '{segment.key}' covers [{segment.start}, {segment.end}), outside the clock [0, {T})")
        unknown = [e for e in segment.entities if e not in objects]
        require(not unknown, f"{what}: segment {k} '{segment.key}' names {unknown}, not among the given objects {sorted(objects)}")
        require(len(set(segment.entities)) == len(segment.entities), f"{what}: segment {k} '{segment.key}' repeats an entity")
        require(segment.entities and segment.anchor == segment.entities[-1],
                f"{what}: segment {k} '{segment.key}' has anchor '{segment.anchor}', which must be its last entity")
    for k in range(1, len(segments)):
        before, after = segments[k - 1], segments[k]
        require(after.start >= before.end,
                f"{what}: segments {k - 1} and {k} are out of order or overlap: {_describe(segments[k - 1:k + 1])}")
    return segments


@contract(Kind.TEMPORAL_SEGMENTER)
def segments_well_formed(ctx: CheckContext) -> None:
    """segment returns a tuple of SkillSegments in time order, not overlapping, inside the
    clock, entities among the given objects (no repeats), anchor the last entity."""
    segmenter = ctx.build()
    for variant in ("pick_place", "two_picks"):
        demo, _ = _case(variant)
        objects = _objects(demo)
        _require_well_formed(f"{variant} demo", segmenter.segment(demo, objects), demo, objects)


@contract(Kind.TEMPORAL_SEGMENTER)
def deterministic(ctx: CheckContext) -> None:
    """The same demonstration and objects give the same segments twice, and from a fresh instance."""
    first, second = ctx.build(), ctx.build()
    for variant in ("pick_place", "two_picks"):
        demo, _ = _case(variant)
        objects = _objects(demo)
        a = tuple(first.segment(demo, objects))
        for other, label in ((first.segment(demo, objects), "two calls"), (second.segment(demo, objects), "a fresh instance")):
            require(tuple(other) == a, f"{variant} demo: {label} gave different segments: {_describe(a)} vs {_describe(tuple(other))}")


@contract(Kind.TEMPORAL_SEGMENTER)
def boundaries_near_truth(ctx: CheckContext) -> None:
    """On the tiny pick-and-place (at 24 and at 10 fps), the skills are the truth's (pick,
    place) and every start and end lies within 1.0 s of the truth's."""
    segmenter = ctx.build()
    for fps, stride in ((24.0, 4), (10.0, 2)):
        demo, truth = _case("pick_place", fps, stride)
        what = f"pick_place demo at {fps:g} fps"
        segments = tuple(segmenter.segment(demo, _objects(demo)))
        names = [s.name for s in segments]
        require(names == [s.name for s in truth.segments],
                f"{what}: got skills {names}, the truth is {[s.name for s in truth.segments]}")
        for got, true in zip(segments, truth.segments, strict=True):
            for edge in ("start", "end"):
                error_s = abs(getattr(got, edge) - getattr(true, edge)) / demo.fps
                require(error_s <= BOUNDARY_TOLERANCE_S,
                        f"{what}: '{got.name}' {edge}s at frame {getattr(got, edge)}, the truth at {getattr(true, edge)} "
                        f"({error_s:.2f} s apart, more than {BOUNDARY_TOLERANCE_S} s)")


@contract(Kind.TEMPORAL_SEGMENTER)
def skills_match_truth(ctx: CheckContext) -> None:
    """On the tiny pick-and-place and the two-pick demo, the skill keys (name, entities,
    anchor) are the truth's, in order."""
    segmenter = ctx.build()
    for variant in ("pick_place", "two_picks"):
        demo, truth = _case(variant)
        segments = tuple(segmenter.segment(demo, _objects(demo)))
        got = [(s.key, s.anchor) for s in segments]
        want = [(s.key, s.anchor) for s in truth.segments]
        require(got == want, f"{variant} demo: got skills {got}, the truth is {want}")


@contract(Kind.TEMPORAL_SEGMENTER)
def no_grasp_gives_no_segments(ctx: CheckContext) -> None:
    """A demonstration in which the gripper never closes holds no skill."""
    segmenter = ctx.build()
    demo, _ = _case("no_grasp")
    segments = tuple(segmenter.segment(demo, _objects(demo)))
    require(segments == (), f"no_grasp demo: expected no segments, got {_describe(segments)}")


@contract(Kind.TEMPORAL_SEGMENTER)
def entities_among_given_objects(ctx: CheckContext) -> None:
    """Objects left out of ``objects`` never appear, even when the demonstration handles them
    (two-pick demo without the mug and the coaster, plus a name the scene lacks); the pick of
    the block stays."""
    segmenter = ctx.build()
    demo, _ = _case("two_picks")
    objects = _objects(demo, "mug", "coaster") | {"giraffe": "a green giraffe"}
    segments = tuple(segmenter.segment(demo, objects))
    for k, segment in enumerate(segments):
        unknown = [e for e in segment.entities if e not in objects]
        require(not unknown, f"two_picks demo without the mug and coaster: segment {k} '{segment.key}' names {unknown}, "
                f"not among the given objects {sorted(objects)}")
    require(any(s.key == "pick[block]" for s in segments),
            f"two_picks demo without the mug and coaster: the pick of the block is gone: {_describe(segments)}")
