"""Where a particle group ends up, as the video shows it.

The kinematic pouring rule (:mod:`caster_validators.pouring`) needs the vessel's tilt, and a
hand that holds a cup to pour hides most of it: the tilt is often not tracked. The spheres
themselves are in plain view once they have landed. For each frame of the judging window:

1. The group's pixels are those of its colour (the scene's ``rgba``: hue within
   ``HUE_TOLERANCE`` of it, saturation and value at least ``SATURATION_SHARE`` and
   ``VALUE_SHARE`` of its own) that differ from frame 0 there (summed RGB difference over
   ``CHANGE``): a static object of the same colour (a blue mug for blue water) is not water,
   water that has landed in it is.
2. The pixels are lifted to ``W`` with the video's depth, made metric by the same
   scale-and-shift fit over the static background that the tracker uses
   (:func:`caster_core.camera.align_depth`), and assigned to the container whose cavity holds
   them (within ``MARGIN_M``; containers at their replayed poses), or to none.
3. The share of the group's pixels in each container, times the group's size, rounded, is how
   many spheres are placed in it (on its cavity floor) for that frame; the rest lie on the
   table under the median of the pixels in no container. Spheres that pile up
   hide each other, so counts are read as shares of what is seen, not as absolute numbers.

A frame with fewer than ``MIN_PIXELS`` group pixels shows nothing new: each frame of the
window takes the last frame at or before it that showed the group (water that has landed stays
put, and a deep mug hides it once it has settled on the floor); before the group is first seen,
the rule's poses stand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from caster_core.camera import align_depth, back_project
from caster_core.cavities import CAVITY_TYPES, container_cavity
from caster_core.geometry import compose_poses, invert_pose, transform_points
from caster_core.specs import TaskSpec
from caster_core.types import Observation, Video

F = NDArray[np.float64]

__all__ = ["SeenGroup", "place_seen", "see_particles"]

HUE_TOLERANCE = 8  # OpenCV hue units (180 per turn)
SATURATION_SHARE, VALUE_SHARE = 0.75, 0.5  # a navy sleeve has the hue of blue water, not its saturation
MARGIN_M = 0.02  # a lifted pixel this close to a cavity counts as inside (depth noise)
MIN_PIXELS = 30
CHANGE = 60  # summed |RGB| difference from frame 0 (0-765) of a pixel where something arrived


@dataclass(frozen=True)
class SeenGroup:
    """A particle group as seen at frames ``frames`` ``(F,)``: per frame, the share of its
    pixels in each container (``shares[name]`` ``(F,)``) and the median point ``W`` ``(F, 3)``
    of those in none (NaN where all are in one), as last seen at or before that frame
    (``seen_at``; NaN shares where the group was never seen)."""

    group: str
    frames: tuple[int, ...]
    shares: dict[str, F]
    elsewhere_W: F
    seen_at: tuple[int, ...] = ()  # per frame, the frame the evidence is from (-1: none)


def _colour_mask(rgb: NDArray[np.uint8], rgba: Sequence[float]) -> NDArray[np.bool_]:
    target = cv2.cvtColor(np.array([[np.asarray(rgba[:3]) * 255]], np.uint8), cv2.COLOR_RGB2HSV)[0, 0].astype(int)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV).astype(int)
    dh = np.abs(hsv[..., 0] - target[0])
    dh = np.minimum(dh, 180 - dh)
    return (dh <= HUE_TOLERANCE) & (hsv[..., 1] >= SATURATION_SHARE * target[1]) & (hsv[..., 2] >= VALUE_SHARE * target[2])


def see_particles(video: Video, task: TaskSpec, observation: Observation, object_names: Sequence[str], poses: F,
                  frames: Sequence[int]) -> list[SeenGroup]:
    """Steps 1 and 2 of the module docstring for every particle group, at ``frames``, with
    the containers at ``poses`` ``(T, M, 7)`` (``W``) of ``object_names``. Empty without video
    depth, observation segmentation or containers."""
    scene = task.scene
    names = list(object_names)
    containers = [o for o in scene.objects if o.shape.type in CAVITY_TYPES and o.name in names]
    if video.depth is None or observation.segmentation is None or not observation.labels or not containers or not scene.particles:
        return []
    background = observation.segmentation == 0
    try:
        a, b = align_depth(video.depth[0], observation.depth, background, 20_000, 10)
    except Exception:  # noqa: BLE001 - no usable background: no visual evidence, the rule decides
        return []
    cavities = {o.name: container_cavity(o) for o in containers}
    seen = []
    frame0 = video.frames[0].astype(np.int16)
    last = max(frames) if len(frames) else 0
    for group in scene.particles:
        # every frame up to the window's end: water that landed stays where it was last seen
        share_by_frame = {o.name: np.full(last + 1, np.nan) for o in containers}
        elsewhere_by_frame = np.full((last + 1, 3), np.nan)
        for t in range(1, last + 1):
            arrived = np.abs(video.frames[t].astype(np.int16) - frame0).sum(axis=-1) > CHANGE
            mask = _colour_mask(video.frames[t], group.rgba) & arrived
            if mask.sum() < MIN_PIXELS:
                continue
            depth = cv2.medianBlur(np.ascontiguousarray(video.depth[t], np.float32), 5)
            mask &= depth > 0
            if mask.sum() < MIN_PIXELS:
                continue
            v, u = np.nonzero(mask)
            p_W = back_project(np.stack([u, v], 1).astype(float), a * depth[v, u] + b, observation.intrinsics, observation.X_WC)
            anywhere = np.zeros(len(p_W), bool)
            for obj in containers:
                p_O = transform_points(invert_pose(poses[t, names.index(obj.name)]), p_W)
                inside = np.all(np.stack(cavities[obj.name].excess(p_O)) <= MARGIN_M, axis=0)
                share_by_frame[obj.name][t] = float(inside.mean())
                anywhere |= inside
            if not anywhere.all():
                elsewhere_by_frame[t] = np.median(p_W[~anywhere], axis=0)
        seen_at = np.flatnonzero(np.isfinite(share_by_frame[containers[0].name]))
        source = [int(seen_at[seen_at <= t][-1]) if np.any(seen_at <= t) else -1 for t in frames]
        shares = {c: np.array([v[s] if s >= 0 else np.nan for s in source]) for c, v in share_by_frame.items()}
        elsewhere = np.array([elsewhere_by_frame[s] if s >= 0 else np.full(3, np.nan) for s in source])
        seen.append(SeenGroup(group=group.name, frames=tuple(int(t) for t in frames), shares=shares, elsewhere_W=elsewhere,
                              seen_at=tuple(source)))
    return seen


def place_seen(task: TaskSpec, object_names: Sequence[str], poses: F, seen: Sequence[SeenGroup]) -> F:
    """``poses`` ``(T, M, 7)`` with, at each seen frame, the group's spheres placed by step 3
    of the module docstring (the first ones in the container with the largest share, on its
    cavity floor; the rest on the table under the median of the pixels in no container);
    other frames and groups unchanged."""
    out = np.array(poses, dtype=np.float64, copy=True)
    names = list(object_names)
    groups = {g.name: g for g in task.scene.particles}
    by_name = {o.name: o for o in task.scene.objects}
    for item in seen:
        group = groups[item.group]
        spheres = [names.index(n) for n in group.names() if n in names]
        for k, t in enumerate(item.frames):
            counts = {c: share[k] for c, share in item.shares.items() if np.isfinite(share[k])}
            if not counts:
                continue
            start = 0
            for container, share in sorted(counts.items(), key=lambda kv: -kv[1]):
                n = min(int(round(share * len(spheres))), len(spheres) - start)
                if n == 0:
                    continue
                cavity = container_cavity(by_name[container])
                X_OP = np.array([0.0, 0.0, cavity.floor_z + group.radius, 1.0, 0.0, 0.0, 0.0])
                out[t, spheres[start:start + n]] = compose_poses(out[t, names.index(container)][None], X_OP[None])[0]
                start += n
            if start < len(spheres):  # the rest lie where the group's other pixels are, on the table
                x, y = item.elsewhere_W[k, :2] if np.all(np.isfinite(item.elsewhere_W[k])) else out[t, spheres[start], :2]
                out[t, spheres[start:]] = [x, y, task.scene.table.height + group.radius, 1.0, 0.0, 0.0, 0.0]
    return out
