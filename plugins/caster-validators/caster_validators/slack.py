"""Loosening a success predicate by a slack, for judging videos rather than physics.

A generated video can show the task done with the object a few centimetres off where physics
would leave it: floating above the pan, sunk into the bowl, a lid a little past its stop. A
validator asks whether the video shows the *goal*, so it widens every geometric tolerance of
the task's predicate by ``slack_m`` (lengths) and ``slack_deg`` (angles). Inside a ``not`` the
same slack tightens instead (clipped at 0), so a negation never gets easier to satisfy by
accident. Fractions (``min_fraction``) and forces are left as they are.
"""

from __future__ import annotations

import math
from typing import Any

from caster_core.predicates import AllPredicate, AnyPredicate, NotPredicate

__all__ = ["LENGTH_FIELDS", "ANGLE_FIELDS", "loosen"]

LENGTH_FIELDS = frozenset({
    "tolerance_m", "above_rim_m", "max_gap_m", "max_sink_m", "overhang_m", "contact_distance_m",
    "mean_tolerance_m", "max_tolerance_m", "coverage_tolerance_m",
})
"""Fields (m) that grow with the slack: each is a distance by which the predicate may miss."""

SIGNED_FIELDS = frozenset({"above_rim_m", "overhang_m"})
"""Length fields that may be negative (a stricter-than-the-boundary rule); the others stay > 0."""

ANGLE_FIELDS = frozenset({"max_tilt_deg", "rotation_tolerance_deg"})
"""Fields (deg) that grow with the angular slack (capped at 180)."""


def loosen(predicate: Any, slack_m: float, slack_deg: float) -> Any:
    """A copy of ``predicate`` (any :data:`caster_core.predicates.Predicate`) with its
    tolerances widened (module docstring); ``hinge_angle`` ranges widen by ``slack_deg`` at
    each bound they have."""
    if isinstance(predicate, (AllPredicate, AnyPredicate)):
        return predicate.model_copy(update={"of": tuple(loosen(p, slack_m, slack_deg) for p in predicate.of)})
    if isinstance(predicate, NotPredicate):
        return predicate.model_copy(update={"of": loosen(predicate.of, -slack_m, -slack_deg)})
    update: dict[str, Any] = {}
    for name in type(predicate).model_fields:
        value = getattr(predicate, name)
        if name in LENGTH_FIELDS:
            update[name] = _grown(value, slack_m, name not in SIGNED_FIELDS)
        elif name in ANGLE_FIELDS:
            update[name] = min(180.0, _grown(value, slack_deg, True))
    if getattr(predicate, "type", None) == "hinge_angle":
        slack_rad = math.radians(slack_deg)
        if predicate.min_rad is not None:
            update["min_rad"] = predicate.min_rad - slack_rad
        if predicate.max_rad is not None:
            update["max_rad"] = predicate.max_rad + slack_rad
        if predicate.min_rad is not None and predicate.max_rad is not None and update["min_rad"] >= update["max_rad"]:
            update["max_rad"] = update["min_rad"] + 1e-6
    return predicate.model_copy(update=update)


def _grown(value: float, slack: float, non_negative: bool) -> float:
    grown = float(value) + slack
    return max(grown, 1e-6) if non_negative else grown
