"""Checks for TransitPlanners, on a Panda built in code: its base at ``(0.1, -0.2, 0)`` in W on
a table at ``z = 0``, a thin post of points (3 cm radius, 0.56 m high) standing where the hand
passes when joint 1 swings from -0.9 to +0.9 rad at the home posture, so that the joint-linear
straight path collides and a detour (over or around the post) exists; a second world has a
blob of points where that swing ends, so that its goal is in collision; a third a small blob
that the swing's fingers graze between joint 1 = 0.06 and 0.39 rad."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.transit import TransitPath, TransitRequest

ROBOT = "panda"
SEED = 7
ENDPOINT_TOLERANCE_RAD = 1e-12
"""How far a path's first and last rows may lie from the request's ends."""


def _X_WB() -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = [0.1, -0.2, 0.0]
    return X


def _swing(q1: float) -> np.ndarray:
    q = robot_spheres(ROBOT).kinematics.home.copy()  # type: ignore[attr-defined]
    q[0] = q1
    return q


@cache
def post_world() -> CollisionWorld:
    """A post of points where the hand passes at joint 1 = 0 (the straight swing hits it)."""
    angles = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    heights = np.arange(0.0, 0.56, 0.02)
    x, y = 0.407, -0.2  # the hand's axis at home, in W
    points = np.array([[x + 0.03 * np.cos(a), y + 0.03 * np.sin(a), z] for a in angles for z in heights])
    return CollisionWorld(ROBOT, _X_WB(), points, table_z=0.0)


@cache
def blob_world() -> CollisionWorld:
    """Points on the hand's spheres where the swing ends (joint 1 = +0.9): that goal collides."""
    spheres = robot_spheres(ROBOT)
    hand = [k for k, link in enumerate(spheres.links) if link == "panda_hand"]
    centres = spheres.centres_W(_swing(0.9)[None], _X_WB())[0, hand]
    offsets = np.array([[dx, dy, dz] for dx in (-0.02, 0.02) for dy in (-0.02, 0.02) for dz in (-0.02, 0.02)])
    return CollisionWorld(ROBOT, _X_WB(), (centres[:, None] + offsets).reshape(-1, 3), table_z=0.0)


@cache
def graze_world() -> CollisionWorld:
    """A small blob of points on the fingers' spheres at joint 1 = 0.225 (home posture
    otherwise): the straight swing from -0.9 to +0.9 grazes it over about 0.3 rad of joint 1,
    between states 0.45 rad apart."""
    spheres = robot_spheres(ROBOT)
    fingers = [k for k, link in enumerate(spheres.links) if link.endswith("finger")]
    centres = spheres.centres_W(_swing(0.225)[None], _X_WB())[0, fingers]
    offsets = np.array([[dx, dy, dz] for dx in (-0.01, 0.01) for dy in (-0.01, 0.01) for dz in (-0.01, 0.01)])
    return CollisionWorld(ROBOT, _X_WB(), (centres[:, None] + offsets).reshape(-1, 3), table_z=0.0)


def straight_request() -> TransitRequest:
    """A short move on the near side of the post: the straight path is free."""
    q_to = _swing(-0.9)
    q_to[3] += 0.3
    q_to[5] -= 0.2
    return TransitRequest(_swing(-0.9), q_to, post_world())


def detour_request() -> TransitRequest:
    """The swing past the post: the straight path collides, a detour exists."""
    return TransitRequest(_swing(-0.9), _swing(0.9), post_world())


def graze_request() -> TransitRequest:
    """The swing past the small blob: only a dense check of the straight path finds it."""
    return TransitRequest(_swing(-0.9), _swing(0.9), graze_world())


def blocked_goal_request() -> TransitRequest:
    return TransitRequest(_swing(-0.9), _swing(0.9), blob_world())


def blocked_start_request() -> TransitRequest:
    return TransitRequest(_swing(0.9), _swing(-0.9), blob_world())


def _answers(ctx_planner: object, requests: Sequence[TransitRequest], seed: int = SEED) -> tuple[TransitPath | None, ...]:
    out = ctx_planner.plan(list(requests), seed)  # type: ignore[attr-defined]
    require(isinstance(out, tuple), f"plan returned a {type(out).__name__}, not a tuple")
    require(len(out) == len(requests), f"{len(out)} answers for {len(requests)} requests")
    for i, answer in enumerate(out):
        require(answer is None or isinstance(answer, TransitPath), f"answer {i} is a {type(answer).__name__}, not a TransitPath or None")
    return out


def _given(answers: Sequence[TransitPath | None], requests: Sequence[TransitRequest]) -> list[tuple[int, TransitPath, TransitRequest]]:
    """The answers that are paths, with their index and request (finding them is for
    :func:`detours_around_obstacle` and :func:`colliding_ends_get_none` to require)."""
    return [(i, a, r) for i, (a, r) in enumerate(zip(answers, requests, strict=True)) if a is not None]


def _ends_match(path: TransitPath, request: TransitRequest, tolerance: float) -> bool:
    return (path.q.shape[1:] == request.q_from.shape
            and float(np.max(np.abs(path.q[0] - request.q_from))) <= tolerance
            and float(np.max(np.abs(path.q[-1] - request.q_to))) <= tolerance)


@contract(Kind.TRANSIT_PLANNER)
def answers_one_per_request(ctx: CheckContext) -> None:
    """plan returns a tuple of one TransitPath or None per request, in the requests' order
    (answer i joins request i's ends), and () for no requests."""
    planner = ctx.build()
    requests = [blocked_goal_request(), straight_request(), detour_request()]
    out = _answers(planner, requests)
    for i, (answer, request) in enumerate(zip(out, requests, strict=True)):
        require(answer is None or _ends_match(answer, request, 1e-6),
                f"answer {i} does not join request {i}'s ends: the answers are not in the requests' order")
    require(_answers(planner, []) == (), "no requests: the answer is not ()")


@contract(Kind.TRANSIT_PLANNER)
def endpoints_are_the_requests(ctx: CheckContext) -> None:
    """A path's first row is the request's q_from and its last row q_to (to 1e-12 rad), one
    value per arm joint."""
    requests = [straight_request(), detour_request()]
    for i, path, request in _given(_answers(ctx.build(), requests), requests):
        require(path.q.shape[1] == len(request.q_from), f"request {i}: rows of {path.q.shape[1]} joints, not {len(request.q_from)}")
        first = float(np.max(np.abs(path.q[0] - request.q_from)))
        last = float(np.max(np.abs(path.q[-1] - request.q_to)))
        require(first <= ENDPOINT_TOLERANCE_RAD and last <= ENDPOINT_TOLERANCE_RAD,
                f"request {i}: the path starts {first:.3g} rad from q_from and ends {last:.3g} rad from q_to")


@contract(Kind.TRANSIT_PLANNER)
def paths_free_within_limits(ctx: CheckContext) -> None:
    """Every row and every joint-linear segment of a path is free in the request's world
    (CollisionWorld.path_free at its default 0.05 rad step; a small blob that only a dense
    check of the straight path meets included), and every row is within the robot's joint
    limits."""
    kinematics = robot_spheres(ROBOT).kinematics
    requests = [straight_request(), detour_request(), graze_request()]
    for seed in (SEED, SEED + 1):
        for i, path, request in _given(_answers(ctx.build(), requests, seed), requests):
            require(request.world.path_free(path.q), f"seed {seed}, request {i}: the path collides (CollisionWorld.path_free)")
            below = path.q < kinematics.lower - 1e-12  # type: ignore[attr-defined]
            above = path.q > kinematics.upper + 1e-12  # type: ignore[attr-defined]
            require(not np.any(below | above), f"seed {seed}, request {i}: rows {sorted(set(np.nonzero(below | above)[0]))} "
                                               f"leave the joint limits")


@contract(Kind.TRANSIT_PLANNER)
def times_respect_velocity_limits(ctx: CheckContext) -> None:
    """On every segment of a path, no joint moves faster than its speed limit (URDF):
    |dq_j| / dt <= v_j."""
    limits = robot_spheres(ROBOT).kinematics.velocity_limits  # type: ignore[attr-defined]
    requests = [straight_request(), detour_request()]
    for i, path, _ in _given(_answers(ctx.build(), requests), requests):
        speed = np.abs(np.diff(path.q, axis=0)) / np.diff(path.times_s)[:, None]
        ratio = float(np.max(speed / limits))
        require(ratio <= 1.0 + 1e-9, f"request {i}: a joint moves at {ratio:.3g} times its speed limit")


@contract(Kind.TRANSIT_PLANNER)
def deterministic(ctx: CheckContext) -> None:
    """The same requests and seed give the same paths (rows and times) twice, and from a fresh
    instance."""
    requests = [detour_request(), straight_request()]
    a, b = ctx.build(), ctx.build()
    once = _answers(a, requests)
    for other, label in ((_answers(a, requests), "two calls"), (_answers(b, requests), "a fresh instance")):
        for i, (x, y) in enumerate(zip(once, other, strict=True)):
            same = (x is None and y is None) or (x is not None and y is not None and np.array_equal(x.q, y.q)
                                                 and np.array_equal(x.times_s, y.times_s))
            require(same, f"{label}: request {i} got a different answer")


@contract(Kind.TRANSIT_PLANNER)
def detours_around_obstacle(ctx: CheckContext) -> None:
    """Where the straight joint-linear path hits the post but a detour exists, the planner
    finds a path, and not the straight line."""
    request = detour_request()
    straight = np.stack([request.q_from, request.q_to])
    require(not request.world.path_free(straight), "fixture: the straight path should hit the post")
    (path,) = _answers(ctx.build(), [request])
    require(path is not None, "no path around the post, though a detour exists")
    assert path is not None
    require(len(path.q) > 2, "the path is the straight line through the post")


@contract(Kind.TRANSIT_PLANNER)
def colliding_ends_get_none(ctx: CheckContext) -> None:
    """A request whose goal (or start) is in collision gets None; a free request in the same
    batch still gets its path."""
    out = _answers(ctx.build(), [straight_request(), blocked_goal_request(), blocked_start_request()])
    require(out[1] is None, "the goal is in collision, yet a path was returned")
    require(out[2] is None, "the start is in collision, yet a path was returned")
    require(out[0] is not None, "the free request batched with them got no path")
