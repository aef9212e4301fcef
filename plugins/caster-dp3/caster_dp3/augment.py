"""Augmentations of a training example in its anchor frame ``A`` (numpy, seeded).

- *Anchor*: one rigid move ``G`` (a turn about ``A``'s z and a shift) of everything in ``A``:
  points, start row and actions move by ``G``, effects become ``G X G^-1``. A skill learned in
  ``A`` holds wherever the anchor stands, so this only says the same thing at other poses.
- *Moving object*: the non-anchor entities move by ``T`` (a new xy in a workspace box, a turn
  about z through their centroid, a shift); the start row moves with them and the actions are
  warped from ``T`` at the first row to identity at the last, so the skill still ends where it
  did relative to the anchor. Effects become ``X T^-1`` (same end, new start). This is right
  for entities the gripper holds; :func:`held_entities` tells which skills those are.
- *Pseudo camera view*: keep only the points a random virtual camera sees, by a z-buffer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from caster_core.skills import SkillExample, rotation_from_6d, rotation_to_6d
from caster_dp3.config import DP3Config

__all__ = ["Augmenter", "Item", "held_entities", "move_entities", "move_everything", "rot_z", "visible_mask"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class Item:
    """What training sees of one example: ``points (N, 3)`` with ``labels (N,)``, the ``start``
    row ``(10,)``, and the rows it learns, ``actions (H, 10)`` or ``effects (E, 9)``."""

    points: F
    labels: NDArray[np.int64]
    start: F
    actions: F | None = None
    effects: F | None = None


def rot_z(angle: float) -> F:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _move_rows(rows: F, R: F, t: F) -> F:
    """Action rows ``(..., 10)`` (or start rows) moved by the rigid ``p -> R p + t``; ``R``
    may be one ``(3, 3)`` or one per row ``(..., 3, 3)`` (``t`` alike)."""
    out = np.array(rows, dtype=np.float64)
    R = np.broadcast_to(R, out.shape[:-1] + (3, 3))
    for lo in (0, 3, 6):
        out[..., lo:lo + 3] = np.einsum("...ij,...j->...i", R, out[..., lo:lo + 3])
    out[..., :3] += t
    return out


def _effect_parts(effects: F) -> tuple[F, F]:
    return rotation_from_6d(effects[..., 3:9]), np.asarray(effects[..., :3], dtype=np.float64)


def _effect_rows(R: F, t: F) -> F:
    return np.concatenate([t, rotation_to_6d(R)], axis=-1)


def move_everything(item: Item, R: F, t: F) -> Item:
    """``item`` after the rigid move ``G: p -> R p + t`` of everything in ``A``."""
    points = item.points @ R.T + t
    start = _move_rows(item.start, R, t)
    actions = None if item.actions is None else _move_rows(item.actions, R, t)
    effects = None
    if item.effects is not None:  # X' = G X G^-1
        RX, tX = _effect_parts(item.effects)
        R2 = R @ RX @ R.T
        t2 = tX @ R.T + t - np.einsum("eij,j->ei", R2, t)
        effects = _effect_rows(R2, t2)
    return replace(item, points=points, start=start, actions=actions, effects=effects)


STILL_TOLERANCE_M = 1e-3
"""An action row within this distance (m) of its start row counts as still at the start."""


def shared_from(actions: NDArray[np.floating], tolerance_m: float) -> int:
    """The first row index at which every example's positions agree within ``tolerance_m``
    (per axis, max minus min over the examples), for ``actions`` ``(K, H, 10)``; ``H - 1`` when
    no row is shared."""
    spread = np.ptp(np.asarray(actions)[:, :, :3], axis=0).max(axis=1)  # (H,)
    shared = np.flatnonzero(spread <= tolerance_m)
    return int(shared[0]) if shared.size else spread.shape[0] - 1


def move_entities(item: Item, moving: Sequence[int], angle: float, shift: F, settle_row: int | None = None) -> Item:
    """``item`` after its ``moving`` entities turn by ``angle`` about z through their centroid
    ``c`` and shift by ``shift`` (``T: p -> Rz (p - c) + c + shift``); the start row moves by
    ``T``, action row ``i`` by ``T`` scaled by a weight that is 1 for the rows still at the start
    and falls linearly to 0 at ``settle_row`` (the last row by default), angle and shift alike;
    the moving entities' effects become ``X T^-1``."""
    mask = np.isin(item.labels, np.asarray(moving))
    if not mask.any():
        return item
    centre = item.points[mask].mean(axis=0)
    R = rot_z(angle)
    points = item.points.copy()
    points[mask] = (points[mask] - centre) @ R.T + centre + shift
    t = centre + shift - R @ centre
    start = _move_rows(item.start, R, t)
    actions = None
    if item.actions is not None:
        rows = item.actions.shape[0]
        settle = rows - 1 if settle_row is None else settle_row
        # rows still at the start (the arm waits while the gripper closes) move with it in full
        away = np.linalg.norm(item.actions[:, :3] - item.start[:3], axis=1) > STILL_TOLERANCE_M
        still = min(int(np.argmax(away)) if away.any() else rows, settle) - 1
        weight = np.clip((settle - np.arange(rows)) / max(settle - max(still, 0), 1), 0.0, 1.0)
        Rs = np.stack([rot_z(angle * w) for w in weight])
        ts = centre + weight[:, None] * shift - np.einsum("hij,j->hi", Rs, centre)
        actions = _move_rows(item.actions, Rs, ts)
    effects = None
    if item.effects is not None:  # X' = X T^-1 for the moving entities
        effects = item.effects.copy()
        RX, tX = _effect_parts(item.effects[list(moving)])
        R2 = RX @ R.T
        effects[list(moving)] = _effect_rows(R2, tX - np.einsum("eij,j->ei", R2, t))
    return replace(item, points=points, start=start, actions=actions, effects=effects)


def visible_mask(points: F, rng: np.random.Generator, elevation_deg: tuple[float, float], distance_m: float,
                 pixel_m: float, tolerance_m: float) -> NDArray[np.bool_]:
    """Which of ``points (N, 3)`` a pinhole camera sees from a random azimuth and an elevation
    in ``elevation_deg``, ``distance_m`` from their centroid and looking at it: each pixel
    (``pixel_m`` wide at the centroid's distance) keeps the points at most ``tolerance_m``
    behind its nearest one."""
    centre = points.mean(axis=0)
    azimuth = rng.uniform(0.0, 2 * np.pi)
    elevation = np.deg2rad(rng.uniform(*elevation_deg))
    eye = centre + distance_m * np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    forward = (centre - eye) / np.linalg.norm(centre - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = points - eye
    depth = np.maximum(relative @ forward, 1e-6)
    focal = distance_m / pixel_m  # pixels per unit of x / depth
    u = np.floor(focal * (relative @ right) / depth).astype(np.int64)
    v = np.floor(focal * (relative @ up) / depth).astype(np.int64)
    u -= u.min()
    v -= v.min()
    pixel = u * (v.max() + 1) + v
    nearest = np.full(int(pixel.max()) + 1, np.inf)
    np.minimum.at(nearest, pixel, depth)
    return depth <= nearest[pixel] + tolerance_m


def held_entities(examples: Sequence[SkillExample], tolerance_m: float) -> bool:
    """Whether, in every example, the TCP's rigid motion from the start row to the last action
    row carries every non-anchor entity's point centroid to within ``tolerance_m`` of where its
    effect puts it (the gripper holds them). False for a skill with the anchor only."""
    if not examples or len(examples[0].entities) < 2:
        return False
    for example in examples:
        R0, R1 = rotation_from_6d(example.start[3:9]), rotation_from_6d(example.actions[-1, 3:9])
        p0, p1 = example.start[:3], example.actions[-1, :3]
        R_tcp = R1 @ R0.T
        for entity in range(len(example.entities) - 1):
            mine = example.points[example.point_entity == entity].astype(np.float64)
            if len(mine) == 0:
                return False
            centre = mine.mean(axis=0)
            by_tcp = R_tcp @ (centre - p0) + p1
            RX, tX = rotation_from_6d(example.effects[entity, 3:9]), example.effects[entity, :3]
            if np.linalg.norm(by_tcp - (RX @ centre + tX)) > tolerance_m:
                return False
    return True


class Augmenter:
    """The three augmentations with the config's ranges and chances; ``moving`` says whether
    the moving-object one applies to this skill. Every call draws the same number of random
    numbers, whatever is applied, so a seeded stream stays aligned."""

    def __init__(self, config: DP3Config, num_entities: int, moving: bool, settle_row: int | None = None) -> None:
        self.config = config
        self.moving = tuple(range(num_entities - 1)) if moving else ()
        self.settle_row = settle_row

    @property
    def active(self) -> bool:
        c = self.config
        return c.anchor_probability > 0 or (bool(self.moving) and c.moving_probability > 0) or c.view_probability > 0

    def __call__(self, item: Item, rng: np.random.Generator) -> tuple[Item, NDArray[np.bool_]]:
        """The augmented item and the mask of its points to keep."""
        c = self.config
        chances = rng.random(3)
        turn = np.deg2rad(rng.uniform(-1.0, 1.0, size=2) * [c.moving_turn_deg, c.anchor_turn_deg])
        shift = rng.uniform(-1.0, 1.0, size=(2, 3)) * np.array([[c.moving_shift_m], [c.anchor_shift_m]])
        place = rng.random(2)
        view_seed = int(rng.integers(0, 2**63 - 1))
        if self.moving and chances[0] < c.moving_probability:
            offset = shift[0].copy()
            if c.moving_workspace_xy_m is not None:
                x0, x1, y0, y1 = c.moving_workspace_xy_m
                centre = item.points[np.isin(item.labels, self.moving)].mean(axis=0)
                offset[:2] += np.array([x0 + place[0] * (x1 - x0), y0 + place[1] * (y1 - y0)]) - centre[:2]
            item = move_entities(item, self.moving, float(turn[0]), offset, self.settle_row)
        if chances[1] < c.anchor_probability:
            item = move_everything(item, rot_z(float(turn[1])), shift[1])
        keep = np.ones(len(item.points), dtype=bool)
        if chances[2] < c.view_probability:
            seen = visible_mask(item.points, np.random.default_rng(view_seed), c.view_elevation_deg, c.view_distance_m,
                                c.view_pixel_m, c.view_depth_tolerance_m)
            if seen.sum() >= max(8, len(seen) // 8):
                keep = seen
        return item, keep
