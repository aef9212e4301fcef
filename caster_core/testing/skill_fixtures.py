"""Synthetic skill examples, built in code, for the skill sampler and effect model contracts.

Two skills, each demonstrated ``per_skill`` times on random point clouds (anchor frame ``A``,
z up, the anchor entity last):

- ``reach[cube,plate]``: a cube of random size stands at a random place on a plate (the anchor,
  a disc around ``A``'s origin). The TCP starts above the plate and moves, gripper pointing
  down, to :data:`REACH_HEIGHT_M` above the cube's point centroid, closing the gripper over the
  last quarter of the rows. Nothing moves: both effect rows are the identity.
- ``push[box,table]``: a box of random yaw stands at a random place on a table patch (the
  anchor). The TCP goes down behind the box and pushes it; the box's effect is a known rigid
  move: its centroid ends at :data:`PUSH_GOAL_XY_M` and it turns by :data:`PUSH_TURN_RAD` about
  its centroid. The table does not move.

So where a skill's actions end and where its object goes depend on the point cloud: a learner
that ignores the points cannot reproduce the examples.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.skills import ACTION_SIZE, EFFECT_SIZE, SkillExample, rotation_from_6d, rotation_to_6d

__all__ = [
    "IDENTITY_EFFECT",
    "PUSH_GOAL_XY_M",
    "PUSH_KEY",
    "PUSH_TURN_RAD",
    "REACH_HEIGHT_M",
    "REACH_KEY",
    "apply_effect",
    "final_positions",
    "skill_examples",
]

F = NDArray[np.float64]

REACH_KEY = "reach[cube,plate]"
PUSH_KEY = "push[box,table]"
REACH_HEIGHT_M = 0.05
"""How far above the cube's centroid a reach ends (m)."""
PUSH_GOAL_XY_M = np.array([0.0, 0.16])
"""Where, in ``A``'s xy, a pushed box's centroid ends (m); it keeps its height."""
PUSH_TURN_RAD = np.deg2rad(20.0)
"""How far a pushed box turns about z, about its centroid."""
IDENTITY_EFFECT = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
"""The effect row of an entity that does not move."""

_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down, x along A's x


def _rot_z(angle: float) -> F:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _box_surface(rng: np.random.Generator, size: F, count: int) -> F:
    """``count`` points on the surface of an axis-aligned box of ``size`` centred at 0."""
    points = rng.uniform(-0.5, 0.5, size=(count, 3)) * size
    axis = rng.integers(0, 3, size=count)
    side = np.where(rng.random(count) < 0.5, -0.5, 0.5)
    points[np.arange(count), axis] = side * size[axis]
    return points


def _disc(rng: np.random.Generator, radius: float, count: int) -> F:
    r = radius * np.sqrt(rng.random(count))
    angle = rng.uniform(0.0, 2 * np.pi, count)
    return np.stack([r * np.cos(angle), r * np.sin(angle), rng.normal(0.0, 0.001, count)], axis=1)


def _start(rng: np.random.Generator) -> F:
    position = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.24, 0.30)])
    R = _rot_z(rng.uniform(-0.3, 0.3)) @ _DOWN
    return np.concatenate([position, rotation_to_6d(R), [0.0]])


def _path(start: F, waypoints: list[F], horizon: int) -> F:
    """``(horizon, 3)`` positions through ``start`` and ``waypoints``, evenly in time, each
    leg eased (smoothstep); the last row is the last waypoint."""
    knots = np.stack([start, *waypoints])
    s = np.linspace(0.0, len(waypoints), horizon + 1)[1:]
    leg = np.minimum(s.astype(int), len(waypoints) - 1)
    u = s - leg
    u = u * u * (3.0 - 2.0 * u)
    return knots[leg] + u[:, None] * (knots[leg + 1] - knots[leg])


def _actions(start: F, positions: F, close_from: float | None) -> F:
    horizon = positions.shape[0]
    actions = np.empty((horizon, ACTION_SIZE))
    actions[:, :3] = positions
    actions[:, 3:9] = start[3:9]
    actions[:, 9] = 0.0
    if close_from is not None:
        actions[int(round(close_from * horizon)):, 9] = 1.0
    return actions


def _effect_row(R: F, t: F) -> F:
    return np.concatenate([t, rotation_to_6d(R)])


def _reach(rng: np.random.Generator, index: int, horizon: int, num_points: int) -> SkillExample:
    side = rng.uniform(0.03, 0.05)
    centre = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), side / 2])
    cube_count = num_points // 3
    cube = _box_surface(rng, np.full(3, side), cube_count) + centre
    plate = _disc(rng, 0.16, num_points - cube_count)
    start = _start(rng)
    target = cube.mean(axis=0) + np.array([0.0, 0.0, REACH_HEIGHT_M])
    positions = _path(start[:3], [target], horizon)
    return SkillExample(
        skill=REACH_KEY, entities=("cube", "plate"),
        points=np.concatenate([cube, plate]).astype(np.float32),
        point_entity=np.r_[np.zeros(cube_count, int), np.ones(num_points - cube_count, int)],
        X_WA=np.array([0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), start=start,
        actions=_actions(start, positions, close_from=0.75),
        effects=np.stack([IDENTITY_EFFECT, IDENTITY_EFFECT]),
        duration_s=2.0, source=f"skill_fixtures reach #{index}",
    )


def _push(rng: np.random.Generator, index: int, horizon: int, num_points: int) -> SkillExample:
    size = np.array([0.06, 0.04, 0.04])
    yaw = rng.uniform(-0.5, 0.5)
    centre = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.14, 0.02), size[2] / 2])
    box_count = num_points // 3
    box = _box_surface(rng, size, box_count) @ _rot_z(yaw).T + centre
    table = np.c_[rng.uniform(-0.22, 0.22, size=(num_points - box_count, 2)), rng.normal(0.0, 0.001, num_points - box_count)]
    centroid = box.mean(axis=0)
    R = _rot_z(PUSH_TURN_RAD)
    goal = np.r_[PUSH_GOAL_XY_M, centroid[2]]
    t = goal - R @ centroid  # p_end = R (p - centroid) + goal
    start = _start(rng)
    direction = (goal - centroid)[:2] / max(np.linalg.norm((goal - centroid)[:2]), 1e-9)
    behind = np.r_[centroid[:2] - 0.05 * direction, 0.03]
    pushed = np.r_[goal[:2] - 0.05 * direction, 0.03]
    positions = _path(start[:3], [behind + [0.0, 0.0, 0.06], behind, pushed], horizon)
    return SkillExample(
        skill=PUSH_KEY, entities=("box", "table"),
        points=np.concatenate([box, table]).astype(np.float32),
        point_entity=np.r_[np.zeros(box_count, int), np.ones(num_points - box_count, int)],
        X_WA=np.array([0.5, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0]), start=start,
        actions=_actions(start, positions, close_from=None),
        effects=np.stack([_effect_row(R, t), IDENTITY_EFFECT]),
        duration_s=3.0, source=f"skill_fixtures push #{index}",
    )


def skill_examples(per_skill: int = 6, horizon: int = 16, num_points: int = 300, seed: int = 0) -> tuple[SkillExample, ...]:
    """``per_skill`` examples of each fixture skill, interleaved (reach, push, reach, ...):
    ``horizon`` action rows, ``num_points`` points each. Same arguments, same examples."""
    rng = np.random.default_rng(seed)
    examples: list[SkillExample] = []
    for index in range(per_skill):
        examples.append(_reach(rng, index, horizon, num_points))
        examples.append(_push(rng, index, horizon, num_points))
    return tuple(examples)


def final_positions(actions: F) -> F:
    """The TCP positions ``(..., 3)`` of the last action rows of ``(..., H, 10)``."""
    return np.asarray(actions, dtype=np.float64)[..., -1, :3]


def apply_effect(row: F, points: F) -> F:
    """Points ``(N, 3)`` moved by an effect row ``(9,)`` (``p_A1 = X_A0A1 p_A0``)."""
    row = np.asarray(row, dtype=np.float64)
    if row.shape != (EFFECT_SIZE,):
        raise ValueError(f"an effect row is ({EFFECT_SIZE},), got {row.shape}")
    return np.asarray(points, dtype=np.float64) @ rotation_from_6d(row[3:9]).T + row[:3]
