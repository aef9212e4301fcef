"""Transit between skills: what a TransitPlanner is asked and what it answers.

A planner with learned skills moves the arm, nothing in its hand, from where one skill ended
to where the next one starts. A :class:`TransitRequest` gives the two joint configurations and
the world to stay clear of (:class:`caster_core.collision.CollisionWorld`: the robot's
collision spheres, the scene's points, the table); a :class:`TransitPath` is a
collision-free joint path between them with times that respect the joint speed limits.
Requests come in batches, so a planner that plans many at once (on a GPU) fits the same
interface as one that plans them in turn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.collision import CollisionWorld
from caster_core.errors import BadInputError

__all__ = ["TransitPath", "TransitRequest", "joint_linear_times"]

F = NDArray[np.float64]


def _frozen(values: object, what: str, ndim: int) -> F:
    array = np.array(values, dtype=np.float64)
    if array.ndim != ndim or not np.all(np.isfinite(array)):
        raise BadInputError(f"{what} must be a finite {ndim}-d array, got shape {array.shape}", "joint positions in rad")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class TransitRequest:
    """Move from ``q_from`` ``(J,)`` to ``q_to`` ``(J,)`` (rad) without touching ``world``."""

    q_from: F
    q_to: F
    world: CollisionWorld

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_from", _frozen(self.q_from, "q_from", 1))
        object.__setattr__(self, "q_to", _frozen(self.q_to, "q_to", 1))
        if self.q_from.shape != self.q_to.shape:
            raise BadInputError(f"q_from {self.q_from.shape} and q_to {self.q_to.shape} differ", "one value per arm joint in both")


@dataclass(frozen=True)
class TransitPath:
    """Joint positions ``q`` ``(N, J)`` rad, first row the request's ``q_from``, last its
    ``q_to``, at ``times_s`` ``(N,)`` (s from the start, 0 first, increasing); linear in
    joint space between rows."""

    q: F
    times_s: F

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _frozen(self.q, "q", 2))
        object.__setattr__(self, "times_s", _frozen(self.times_s, "times_s", 1))
        if len(self.times_s) != len(self.q) or len(self.q) < 2:
            raise BadInputError(f"a transit path needs N >= 2 rows and N times, got {len(self.q)} and {len(self.times_s)}",
                                "the first row the start, the last the goal")
        if self.times_s[0] != 0.0 or np.any(np.diff(self.times_s) <= 0.0):
            raise BadInputError("times_s must start at 0 and increase", "seconds from the start of the transit")

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])


MIN_SEGMENT_S = 1e-3
"""Shortest segment duration :func:`joint_linear_times` gives (s), so that a segment that does
not move (``q_from == q_to``) still has increasing times."""


def joint_linear_times(q: object, velocity_limits_rad_s: object, speed_fraction: float = 1.0) -> F:
    """Times ``(N,)`` s for the joint-linear path through the rows of ``q`` ``(N, J)``: each
    segment takes the time its slowest-to-arrive joint needs at ``speed_fraction`` (in (0, 1])
    of its speed limit ``velocity_limits_rad_s`` ``(J,)``, at least :data:`MIN_SEGMENT_S`."""
    q = np.asarray(q, dtype=np.float64)
    limits = np.asarray(velocity_limits_rad_s, dtype=np.float64)
    if q.ndim != 2 or limits.shape != q.shape[1:] or not np.all(limits > 0):
        raise BadInputError(f"q {q.shape} needs (N, J) and velocity limits {limits.shape} (J,) > 0", "rad and rad/s")
    if not 0.0 < speed_fraction <= 1.0:
        raise BadInputError(f"speed_fraction must be in (0, 1], got {speed_fraction}", "a fraction of the joint speed limits")
    durations = np.max(np.abs(np.diff(q, axis=0)) / (speed_fraction * limits), axis=1, initial=0.0)
    return np.concatenate([[0.0], np.cumsum(np.maximum(durations, MIN_SEGMENT_S))])
