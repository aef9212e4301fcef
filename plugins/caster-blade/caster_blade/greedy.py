"""The ``greedy`` Planner: each skeleton's skills in turn, each with the first sampled
trajectory that passes the kinematic check (BLADE's execution of its symbolic plan).

Per call of the skeleton, from the state the previous calls left:

1. the transit to the skill's demonstrated start, where it has one
   (:func:`caster_core.skill_planning.to_demonstrated_start`);
2. ``samples_per_skill`` trajectories from the sampler; the first whose straight Cartesian
   path has IK within the limits (:func:`caster_core.skill_planning.follow`) is taken;
3. the effect model's paired prediction moves the entities, so that the next skill is asked
   about where they are expected to be (BLADE looks at the scene again; an open-loop plan can
   only predict it).

Nothing is checked against the rest of the scene: no sweep of the arm, no collision of the
predicted effect, no other sample tried once one is taken. A call none of whose samples
passes fails the skeleton at that call, and the prefix goes back to the proposer. Nodes are
identified by their path, as in ``stack_dfs``, so the tree is one tree over every skeleton.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from caster_blade.specs import GreedyConfig
from caster_core.errors import BadInputError
from caster_core.kinematics import RobotKinematics
from caster_core.logs import get_logger
from caster_core.planning import PlanningProblem, Skeleton, SkillCall, achieves, format_skeleton
from caster_core.skill_planning import (
    Plan,
    PlannedSkill,
    PlanState,
    SearchNode,
    SkillLibrary,
    SkillScene,
    after_effect,
    follow,
    skeleton_record,
    skill_query,
    timed,
    to_demonstrated_start,
)

__all__ = ["GreedyPlanner"]

NodePath = tuple[tuple[str, int], ...]


class GreedyPlanner:
    """First feasible sample per skill (module docstring)."""

    def __init__(self, config: GreedyConfig | None = None) -> None:
        self.config = config or GreedyConfig()
        self.log = get_logger(plugin="greedy")

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        """A plan for ``problem`` from ``proposer``'s skeletons, each taken greedily."""
        unknown = [c.key for c in problem.skills if c not in library.grounding]
        if unknown:
            raise BadInputError(f"planner 'greedy': the problem offers calls the library cannot run: {', '.join(unknown)}",
                                "build the problem from SkillLibrary.calls")
        started = time.perf_counter()
        tree = _Tree()
        kinematics = RobotKinematics.load(scene.robot)
        memo: dict[tuple[NodePath, str], tuple[NodePath, PlanState, PlannedSkill] | None] = {}  # (path, call) -> what it took
        failed: list[Skeleton] = []
        records: list[dict[str, object]] = []
        best: tuple[int, tuple[PlannedSkill, ...], tuple[int, ...]] = (0, (), ())
        reason = f"no skeleton found in {self.config.max_skeletons} tried"
        for index in range(self.config.max_skeletons):
            proposed = proposer.propose(problem, tuple(failed), 1)  # type: ignore[attr-defined]
            if not proposed:
                reason = f"the proposer has no skeleton left after {index} failed"
                break
            skeleton = tuple(proposed[0])
            state, path, steps, ids = scene.start(), (), [], [0]
            for call in skeleton:
                if (path, call.key) not in memo:
                    memo[path, call.key] = self._take(path, state, call, scene, library, kinematics, transit, seed, index, tree)
                taken = memo[path, call.key]
                if taken is None:
                    break
                path, state, step = taken
                steps.append(step)
                ids.append(tree.ids[path])
                done = sum(any(achieves(s.call, atom) for s in steps) for atom in problem.atoms)
                if done > best[0]:
                    best = (done, tuple(steps), tuple(ids))
            if len(steps) == len(skeleton):
                tree.mark(path, "goal")
                records.append(skeleton_record(index, skeleton, "found"))
                return Plan(tuple(steps), tuple(records), tree.nodes(), tuple(ids), f"skeleton {index + 1} instantiated",
                            round(time.perf_counter() - started, 3))
            prefix = skeleton[:len(steps) + 1]
            failed.append(prefix)
            records.append(skeleton_record(index, skeleton, "failed", failed_prefix=format_skeleton(prefix),
                                           why=tree.reason(path) or "every sample rejected"))
        _, steps_best, ids_best = best
        return Plan((), tuple(records), tree.nodes(), (), reason, round(time.perf_counter() - started, 3), partial=steps_best,
                    partial_solution=ids_best)

    def _take(self, path: NodePath, state: PlanState, call: SkillCall, scene: SkillScene, library: SkillLibrary,
              kinematics: RobotKinematics, transit: object, seed: int, index: int,
              tree: _Tree) -> tuple[NodePath, PlanState, PlannedSkill] | None:
        """``call`` after ``path``: its first feasible sample's node, state and step; None where none passes."""
        c = self.config
        words = [seed, len(path), *(s for _, s in path), *(sum(map(ord, k)) for k, _ in path), sum(map(ord, call.key))]
        call_seed = int(np.random.SeedSequence(words).generate_state(1)[0] % (2**31))
        start, transit_path, why = to_demonstrated_start(scene, library, kinematics, transit, state, call, c.transit_margin_m, call_seed)
        if why:
            tree.add(path + ((call.key, -1),), path, index, call.key, None, "transit", why)
            tree.explain(path, f"{call.key}: {why}")
            return None
        tree.mark(path, "expanded")
        query, X_WA = skill_query(scene, library, start, call)
        drawn = library.sampler.sample(query, c.samples_per_skill, call_seed)
        effects = library.effects.predict(query, c.samples_per_skill, call_seed)
        for i in range(c.samples_per_skill):
            child = path + ((call.key, i),)
            candidate = follow(kinematics, scene.X_WB, X_WA, drawn[i], start.q, start.grip)
            if not candidate.ok:
                tree.add(child, path, index, call.key, i, "kinematics", "no IK along the path, or a joint-limit/branch jump")
                continue
            after = after_effect(scene, start, call, effects[i], X_WA, candidate)
            moved = {e: after.poses_W[e] for e in call.entities
                     if e not in scene.fixed and not np.allclose(after.poses_W[e], start.poses_W[e], atol=1e-6)}
            tree.add(child, path, index, call.key, i, "open", "", {e: tuple(float(v) for v in X[:3, 3]) for e, X in moved.items()})
            step = PlannedSkill(call, library.grounding[call], i, transit_path, candidate.q,
                                timed(candidate, start.q, float(library.entry(call)["mean_duration_s"]), kinematics), candidate.grip, moved)
            return child, after, step
        tree.explain(path, f"{call.key}: every sample rejected ({c.samples_per_skill} x kinematics)")
        return None


class _Tree:
    """Search nodes by path; the root is node 0."""

    def __init__(self) -> None:
        self.ids: dict[NodePath, int] = {(): 0}
        self._nodes: dict[int, SearchNode] = {0: SearchNode(0, None, 0, 0, None, None, "open")}

    def add(self, path: NodePath, parent: NodePath, skeleton: int, call: str, sample: int | None, status: str, reason: str,
            predicted: dict[str, tuple[float, float, float]] | None = None) -> None:
        if path not in self.ids:
            self.ids[path] = len(self.ids)
            self._nodes[self.ids[path]] = SearchNode(self.ids[path], self.ids[parent], skeleton, len(path), call, sample, status, reason,
                                                      predicted or {})

    def mark(self, path: NodePath, status: str) -> None:
        i = self.ids[path]
        self._nodes[i] = replace(self._nodes[i], status=status)

    def explain(self, path: NodePath, reason: str) -> None:
        i = self.ids[path]
        self._nodes[i] = replace(self._nodes[i], reason=reason)

    def reason(self, path: NodePath) -> str:
        return self._nodes[self.ids[path]].reason

    def nodes(self) -> tuple[SearchNode, ...]:
        return tuple(self._nodes[i] for i in sorted(self._nodes))
