"""Config and spec of the ``ompl`` TransitPlanner. Light: imports nothing heavy (OMPL is
imported by the factory).

Config block (a transit planner is called by a skill planner, not a pipeline stage)::

    {plugin: ompl, time_limit_s: 2.0, speed_fraction: 0.5}
"""

from __future__ import annotations

from pydantic import Field

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["OMPL", "OMPLConfig"]


class OMPLConfig(PluginConfig):
    """How long ``ompl`` searches, how finely it checks motions and how fast the path runs."""

    time_limit_s: float = Field(default=2.0, gt=0.0, le=600.0, description=(
        "Most wall-clock seconds RRT-Connect searches one request (simplification not counted); "
        "a request not solved by then gets None."))
    max_motion_checks: int = Field(default=20_000, ge=1, description=(
        "Most motion checks (joint-linear segments) RRT-Connect makes for one request. This budget, "
        "not the clock, is what ends a search deterministically: same requests and seed, same answers, "
        "as long as it runs out before time_limit_s."))
    check_step_rad: float = Field(default=0.05, gt=0.0, le=0.05, description=(
        "Largest joint step (rad) between the states a motion check tests (CollisionWorld.segments_free); "
        "0.05 tests exactly the states of CollisionWorld.path_free. Every answer is verified with path_free."))
    simplify: bool = Field(default=True, description=(
        "Shorten and smooth the found path with OMPL's PathSimplifier (simplifyMax), every change motion-checked."))
    speed_fraction: float = Field(default=0.5, gt=0.0, le=1.0, description=(
        "Fraction of each joint's speed limit (URDF) the path runs at: each segment lasts as long as its "
        "slowest-to-arrive joint needs at that speed."))


OMPL = PluginSpec(
    kind=Kind.TRANSIT_PLANNER,
    name="ompl",
    factory="caster_ompl.rrt_connect:OMPLTransitPlanner",
    config=OMPLConfig,
    summary="OMPL RRT-Connect in joint space against the request's CollisionWorld; the straight line first; "
            "simplified, verified with path_free, timed at a fraction of the joint speed limits.",
    install_hint="pip install -e plugins/caster-ompl",
)
