"""The ``ompl`` TransitPlanner: OMPL's RRT-Connect in the arm's joint space.

Per request, in order: ends outside the joint limits or in collision get None; a free straight
joint-linear path is returned as it is (two rows); otherwise RRT-Connect searches the
``RealVectorStateSpace`` bounded by the joint limits, states valid where
:meth:`CollisionWorld.in_collision <caster_core.collision.CollisionWorld.in_collision>` is
false and motions valid where :meth:`~caster_core.collision.CollisionWorld.segments_free` is
true (the very states ``path_free`` tests, one numpy batch per motion), until it connects, the
motion-check budget is spent or the time limit passes. The path is simplified (OMPL's
``simplifyMax``: vertex reduction, shortcuts, B-spline smoothing, every change motion-checked),
verified with ``path_free`` and the limits (a failed verification is searched again at
``path_free``'s own step, then given up), and timed by :func:`caster_core.transit.joint_linear_times`.

Seeding: OMPL seeds every random generator it creates from one process-wide seed
(``ompl.util.RNG.setSeed``); it is set before each request is set up, to a value drawn from
``(seed, request index)``, so that a request's search repeats exactly. OMPL reports setting it
again as an error; the planner's log level hides that (and OMPL's progress lines) while it plans.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.transit import TransitPath, TransitRequest, joint_linear_times
from caster_ompl.specs import OMPLConfig

__all__ = ["OMPLTransitPlanner"]

F = NDArray[np.float64]

PATH_FREE_STEP_RAD = 0.05
"""The step of :meth:`CollisionWorld.path_free`'s default check, which the answers must pass."""


class _Motions(ob.MotionValidator):
    """Motion validity by :meth:`CollisionWorld.segments_free`, counted."""

    def __init__(self, si: ob.SpaceInformation, world: CollisionWorld, dimension: int, step_rad: float) -> None:
        super().__init__(si)
        self.world, self.dimension, self.step_rad = world, dimension, step_rad
        self.checks = 0

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:  # noqa: N802 - OMPL's name
        self.checks += 1
        a = np.array(s1[0:self.dimension])[None]
        b = np.array(s2[0:self.dimension])[None]
        return bool(self.world.segments_free(a, b, self.step_rad)[0])


class OMPLTransitPlanner:
    """RRT-Connect per request; see the module docstring."""

    def __init__(self, config: OMPLConfig | None = None) -> None:
        self.config = config or OMPLConfig()

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        requests = tuple(requests)
        seeds = np.random.SeedSequence(seed).generate_state(max(1, len(requests)))
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LOG_NONE)
        try:
            return tuple(self._plan_one(r, int(s) % (2**31 - 1) + 1) for r, s in zip(requests, seeds, strict=False))
        finally:
            ou.setLogLevel(level)

    def _plan_one(self, request: TransitRequest, ompl_seed: int) -> TransitPath | None:
        world = request.world
        kinematics = robot_spheres(world.robot).kinematics
        lower, upper = kinematics.lower, kinematics.upper  # type: ignore[attr-defined]
        ends = np.stack([request.q_from, request.q_to])
        if ends.shape[1] != len(lower) or np.any(ends < lower) or np.any(ends > upper) or np.any(world.in_collision(ends)):
            return None
        q: F | None = ends if world.path_free(ends) else None
        step = self.config.check_step_rad
        while q is None:
            q = self._search(request, lower, upper, step, ompl_seed)
            if q is None:
                return None
            q[0], q[-1] = request.q_from, request.q_to
            if not (world.path_free(q) and np.all((q >= lower) & (q <= upper))):
                if step == PATH_FREE_STEP_RAD:
                    return None
                q, step = None, PATH_FREE_STEP_RAD
        times = joint_linear_times(q, kinematics.velocity_limits, self.config.speed_fraction)  # type: ignore[attr-defined]
        return TransitPath(q, times)

    def _search(self, request: TransitRequest, lower: F, upper: F, step_rad: float, ompl_seed: int) -> F | None:
        """RRT-Connect (then simplification) from ``q_from`` to ``q_to``: the path's states
        ``(N, J)``, or None when the budget or the time ran out."""
        J = len(lower)
        ou.RNG.setSeed(ompl_seed)
        space = ob.RealVectorStateSpace(J)
        bounds = ob.RealVectorBounds(J)
        for j in range(J):
            bounds.setLow(j, float(lower[j]))
            bounds.setHigh(j, float(upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        world = request.world
        setup.setStateValidityChecker(lambda state: not bool(world.in_collision(np.array(state[0:J])[None])[0]))
        si = setup.getSpaceInformation()
        motions = _Motions(si, world, J, step_rad)
        si.setMotionValidator(motions)
        start, goal = space.allocState(), space.allocState()
        start[0:J] = [float(v) for v in request.q_from]
        goal[0:J] = [float(v) for v in request.q_to]
        setup.setStartAndGoalStates(start, goal)
        setup.setPlanner(og.RRTConnect(si))
        budget = self.config.max_motion_checks
        done = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(self.config.time_limit_s),
            ob.PlannerTerminationCondition(lambda: motions.checks >= budget),
        )
        setup.solve(done)
        if not setup.haveExactSolutionPath():
            return None
        if self.config.simplify:
            setup.simplifySolution()
        path = setup.getSolutionPath()
        return np.array([path.getState(i)[0:J] for i in range(path.getStateCount())], dtype=np.float64)
