"""Deliberately broken transit planners: each breaks exactly one check (see
:data:`TRANSIT_INTENDED_FAILURES`); :mod:`caster_core.testing.fakes.broken` lists them with
the other broken fakes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core.plugin import PluginSpec
from caster_core.testing.fakes.transit import FAKE_TRANSIT_PLANNER, FakeTransitPlanner
from caster_core.transit import TransitPath, TransitRequest, joint_linear_times

F = NDArray[np.float64]


class BrokenFoundFirstTransitPlanner(FakeTransitPlanner):
    """Puts the paths it found first and the Nones last, out of the requests' order."""

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        out = super().plan(requests, seed)
        return tuple(a for a in out if a is not None) + tuple(a for a in out if a is None)


class BrokenFloat32TransitPlanner(FakeTransitPlanner):
    """Hands back its rows rounded to float32, ends included."""

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        out = super().plan(requests, seed)
        return tuple(None if a is None else TransitPath(a.q.astype(np.float32).astype(np.float64), a.times_s) for a in out)


class BrokenCoarseTransitPlanner(FakeTransitPlanner):
    """Checks its segments every 0.5 rad, ten times coarser than path_free."""

    def _check_step_rad(self) -> float:
        return 0.5


class BrokenFastTransitPlanner(FakeTransitPlanner):
    """Times its segments at 1.5 times the joint speed limits."""

    def _times(self, q: F, velocity_limits: F) -> F:
        return joint_linear_times(q, 3.0 * velocity_limits, self.SPEED_FRACTION)


class BrokenUnseededTransitPlanner(FakeTransitPlanner):
    """Draws its detours from an unseeded generator."""

    def _rng(self, seed: int) -> np.random.Generator:
        return np.random.default_rng()


class BrokenStraightOnlyTransitPlanner(FakeTransitPlanner):
    """Tries the straight line only: None wherever it collides."""

    ROUNDS = 0


class BrokenBestEffortTransitPlanner(FakeTransitPlanner):
    """Returns the straight line where it found no path, colliding ends included."""

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        out = super().plan(requests, seed)
        limits = [self._kinematics(r).velocity_limits for r in requests]
        return tuple(a if a is not None else TransitPath(q := np.stack([r.q_from, r.q_to]), self._times(q, v))
                     for a, r, v in zip(out, requests, limits, strict=True))

    @staticmethod
    def _kinematics(request: TransitRequest) -> object:
        from caster_core.collision import robot_spheres

        return robot_spheres(request.world.robot).kinematics


def _broken(name: str, factory: type, summary: str) -> PluginSpec:
    return PluginSpec(kind=FAKE_TRANSIT_PLANNER.kind, name=name, factory=factory, summary=f"Broken on purpose: {summary}")


BROKEN_FOUND_FIRST_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_found_first", BrokenFoundFirstTransitPlanner,
                                             "found paths first, Nones last.")
BROKEN_FLOAT32_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_float32", BrokenFloat32TransitPlanner,
                                         "rows rounded to float32.")
BROKEN_COARSE_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_coarse", BrokenCoarseTransitPlanner,
                                        "segments checked every 0.5 rad.")
BROKEN_FAST_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_fast", BrokenFastTransitPlanner,
                                      "1.5 times the speed limits.")
BROKEN_UNSEEDED_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_unseeded", BrokenUnseededTransitPlanner,
                                          "unseeded detours.")
BROKEN_STRAIGHT_ONLY_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_straight_only", BrokenStraightOnlyTransitPlanner,
                                               "the straight line or nothing.")
BROKEN_BEST_EFFORT_TRANSIT_PLANNER = _broken("broken_fake_transit_planner_best_effort", BrokenBestEffortTransitPlanner,
                                             "the straight line where nothing was found.")

TRANSIT_INTENDED_FAILURES: dict[str, str] = {
    BROKEN_FOUND_FIRST_TRANSIT_PLANNER.name: "transit_planner.answers_one_per_request",
    BROKEN_FLOAT32_TRANSIT_PLANNER.name: "transit_planner.endpoints_are_the_requests",
    BROKEN_COARSE_TRANSIT_PLANNER.name: "transit_planner.paths_free_within_limits",
    BROKEN_FAST_TRANSIT_PLANNER.name: "transit_planner.times_respect_velocity_limits",
    BROKEN_UNSEEDED_TRANSIT_PLANNER.name: "transit_planner.deterministic",
    BROKEN_STRAIGHT_ONLY_TRANSIT_PLANNER.name: "transit_planner.detours_around_obstacle",
    BROKEN_BEST_EFFORT_TRANSIT_PLANNER.name: "transit_planner.colliding_ends_get_none",
}
"""Broken transit planner's spec name -> the one check it must fail."""

BROKEN_TRANSIT_SPECS: tuple[PluginSpec, ...] = tuple(
    spec for spec in globals().copy().values() if isinstance(spec, PluginSpec) and spec.name in TRANSIT_INTENDED_FAILURES
)
"""Every broken transit planner's spec."""
