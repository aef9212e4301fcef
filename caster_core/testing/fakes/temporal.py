"""A fake TemporalSegmenter: cuts a demonstration where the commanded gripper changes."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.demos import Demonstration, SkillSegment
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["FAKE_TEMPORAL_SEGMENTER", "FakeTemporalSegmenter", "FakeTemporalSegmenterConfig", "command_events"]


class FakeTemporalSegmenterConfig(PluginConfig):
    settle_s: float = Field(default=0.25, ge=0, description="Added to each command change: how long the fingers take to close or open (s).")
    max_grasp_distance_m: float = Field(
        default=0.1, gt=0, description="A grasp names the nearest given movable object's centre within this distance of the TCP (m); none = no pick.",
    )


def command_events(gripper_targets: NDArray[np.float64]) -> list[tuple[int, int]]:
    """``(close frame, open frame)`` of each stretch the command is above 0.5 (the open frame
    is ``T`` when it never opens again)."""
    closed = np.asarray(gripper_targets) > 0.5
    edges = np.flatnonzero(np.diff(closed.astype(np.int8))) + 1
    starts = [0] if closed[0] else []
    changes = sorted(starts + [int(e) for e in edges])
    return [(changes[k], changes[k + 1] if k + 1 < len(changes) else closed.size) for k in range(0, len(changes), 2)]


class FakeTemporalSegmenter:
    """``pick`` up to ``settle_s`` after each close command, ``place`` from there to
    ``settle_s`` after the next open command (the last one to the end). The picked object is
    the given movable object whose initial centre is nearest the TCP at the close command (a
    pick with none within ``max_grasp_distance_m`` is dropped with its place); the target is
    the other given object whose initial centre is nearest the TCP at the open command."""

    def __init__(self, config: FakeTemporalSegmenterConfig) -> None:
        self.config = config

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        T, settle = demo.num_frames, int(round(self.config.settle_s * demo.fps))
        centres = {o.name: (np.asarray(o.pose[:3], float), o.fixed) for o in demo.task.scene.objects if o.name in objects}
        events = command_events(demo.gripper_targets)
        segments: list[SkillSegment] = []
        start = 0
        for k, (close, open_) in enumerate(events):
            grasp = min(close + settle, T - 1)
            release = T if k == len(events) - 1 or open_ >= T else min(open_ + settle, T)
            held = self._nearest(demo.ee_poses[close, :3], {n: c for n, (c, fixed) in centres.items() if not fixed})
            if held is not None and held[1] <= self.config.max_grasp_distance_m:
                name = held[0]
                target = self._nearest(demo.ee_poses[min(open_, T - 1), :3], {n: c for n, (c, _) in centres.items() if n != name})
                if start < grasp:
                    segments.append(SkillSegment("pick", start, grasp, (name,), name))
                if target is not None and grasp < release:
                    segments.append(SkillSegment("place", grasp, release, (name, target[0]), target[0]))
            start = release
        return tuple(segments)

    @staticmethod
    def _nearest(point: NDArray[np.float64], centres: Mapping[str, NDArray[np.float64]]) -> tuple[str, float] | None:
        if not centres:
            return None
        distances = {name: float(np.linalg.norm(centre - point)) for name, centre in sorted(centres.items())}
        name = min(distances, key=lambda n: distances[n])
        return name, distances[name]


FAKE_TEMPORAL_SEGMENTER = PluginSpec(
    kind=Kind.TEMPORAL_SEGMENTER,
    name="fake_temporal_segmenter",
    factory=FakeTemporalSegmenter,
    config=FakeTemporalSegmenterConfig,
    summary="Test fake: cuts at the commanded gripper changes, names objects by centre distance.",
)
