"""A fake TransitPlanner that plans every request of a batch together, as numpy arrays: the
straight line first, then rounds of random one-waypoint detours drawn for all open requests
at once, their segments checked in one batch per world. It stands for a GPU planner (cuRobo
plans a batch of requests in parallel) behind the same interface."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.plugin import Kind, PluginSpec
from caster_core.transit import TransitPath, TransitRequest, joint_linear_times

__all__ = ["FAKE_TRANSIT_PLANNER", "FakeTransitPlanner"]

F = NDArray[np.float64]


def segments_free(worlds: Sequence[CollisionWorld], q_a: F, q_b: F, max_step_rad: float = 0.05) -> NDArray[np.bool_]:
    """``(S,)``: segment ``s`` from ``q_a[s]`` to ``q_b[s]`` free in ``worlds[s]``; one batch
    per distinct world."""
    free = np.zeros(len(q_a), dtype=bool)
    groups: dict[int, list[int]] = {}
    for s, world in enumerate(worlds):
        groups.setdefault(id(world), []).append(s)
    for rows in groups.values():
        free[rows] = worlds[rows[0]].segments_free(q_a[rows], q_b[rows], max_step_rad)
    return free


class FakeTransitPlanner:
    """Batched random detours: every request's straight line, then up to ``ROUNDS`` rounds of
    ``CANDIDATES`` waypoints per open request (the ends' midpoint plus Gaussian noise growing
    each round, clipped into the limits), the first free two-segment path kept; ends outside
    the limits or in collision get None. Times at ``SPEED_FRACTION`` of the speed limits."""

    ROUNDS = 6
    CANDIDATES = 32
    SPEED_FRACTION = 0.5
    MAX_STEP_RAD = 0.05

    def __init__(self, config: object = None) -> None:
        self.config = config

    def _rng(self, seed: int) -> np.random.Generator:
        return np.random.default_rng(seed)

    def _check_step_rad(self) -> float:
        return self.MAX_STEP_RAD

    def _times(self, q: F, velocity_limits: F) -> F:
        return joint_linear_times(q, velocity_limits, self.SPEED_FRACTION)

    def _waypoints(self, mid: F, lower: F, upper: F, scale: float, rng: np.random.Generator) -> F:
        noise = rng.normal(size=(mid.shape[0], self.CANDIDATES, mid.shape[1]))
        return np.clip(mid[:, None] + scale * 0.5 * (upper - lower)[:, None] * noise, lower[:, None], upper[:, None])

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        requests = tuple(requests)
        R = len(requests)
        if R == 0:
            return ()
        rng = self._rng(seed)
        worlds = [r.world for r in requests]
        kinematics = [robot_spheres(w.robot).kinematics for w in worlds]
        lower = np.stack([k.lower for k in kinematics])  # type: ignore[attr-defined]
        upper = np.stack([k.upper for k in kinematics])  # type: ignore[attr-defined]
        start = np.stack([r.q_from for r in requests])
        goal = np.stack([r.q_to for r in requests])
        step = self._check_step_rad()
        within = np.all((start >= lower) & (start <= upper) & (goal >= lower) & (goal <= upper), axis=1)
        # The ends themselves: a zero-length segment checks just its state.
        ends_free = segments_free(worlds, start, start, step) & segments_free(worlds, goal, goal, step)
        open_ = within & ends_free
        paths: list[F | None] = [None] * R
        straight = np.zeros(R, dtype=bool)
        straight[open_] = segments_free([worlds[i] for i in np.nonzero(open_)[0]], start[open_], goal[open_], step)
        for i in np.nonzero(straight)[0]:
            paths[i] = np.stack([start[i], goal[i]])
        open_ &= ~straight
        mid = 0.5 * (start + goal)
        for round_ in range(self.ROUNDS):
            waypoints = self._waypoints(mid, lower, upper, 0.25 * (round_ + 1), rng)  # (R, C, J), every request
            rows = np.nonzero(open_)[0]
            if rows.size == 0:
                break
            C = self.CANDIDATES
            owner = np.repeat(rows, C)
            w = waypoints[rows].reshape(-1, start.shape[1])
            seg_worlds = [worlds[i] for i in owner]
            first = segments_free(seg_worlds, start[owner], w, step)
            second = np.zeros_like(first)
            second[first] = segments_free([seg_worlds[k] for k in np.nonzero(first)[0]], w[first], goal[owner][first], step)
            ok = (first & second).reshape(rows.size, C)
            for n, i in enumerate(rows):
                if ok[n].any():
                    c = int(np.argmax(ok[n]))
                    paths[i] = np.stack([start[i], waypoints[i, c], goal[i]])
                    open_[i] = False
        return tuple(None if q is None else TransitPath(q, self._times(q, k.velocity_limits))  # type: ignore[attr-defined]
                     for q, k in zip(paths, kinematics, strict=True))


FAKE_TRANSIT_PLANNER = PluginSpec(
    kind=Kind.TRANSIT_PLANNER,
    name="fake_transit_planner",
    factory=FakeTransitPlanner,
    summary="Fake: batched random one-waypoint detours for all requests at once, numpy.",
)
