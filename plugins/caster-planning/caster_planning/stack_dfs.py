"""The ``stack_dfs`` Planner: depth-first search over skill skeletons with sampled trajectories,
transit planning, predicted effects and backtracking (STACK's Algorithm 1).

For each skeleton the proposer gives (one at a time, the failed prefixes so far excluded):

1. a LIFO stack holds search nodes, the root first: a node is the predicted state after the
   skills of its path (:class:`caster_core.skill_planning.PlanState`);
2. pop a node; if its path covers the skeleton, that is the plan. Otherwise expand it with
   the skeleton's next call:

   a. **transit**: a skill whose demonstrations all started from one TCP pose (``start_W``
      of its skill table: a pick from home) starts there; the arm, hand empty, gets there by
      the TransitPlanner, clear of every entity's predicted points and the table. No path:
      the node fails;
   b. ``samples_per_skill`` (M) trajectories from the sampler and M effects from the effect
      model, asked about the entities' predicted points in the anchor's predicted frame; an
      entity that most demonstrations of the skill left where it was stays there
      (``keep_unmoved``: the skill table's ``moved`` share under one half; a pick that ends as
      the fingers close moves its mug in one demonstration of ten, and the model's few
      centimetres of noise would misplace what the next skill is asked about);
   c. per sample, the **transition check**: its straight Cartesian path from the arm's
      state has IK within the limits (:func:`caster_core.skill_planning.follow`), and the arm
      along it stays clear of every entity the skill does not act on (``sweep_margin_m``;
      a closed door in front of what it reaches for), of one that only a predicted effect
      put where it is ``sweep_predicted_allowance_m`` less (the prediction is that far off);
   d. per sample, the **effect**: the entities moved by the paired predicted effect; a moved
      entity whose points collide with any other entity's (by more than a shift of
      ``collision_allowance_m`` undoes) or sink under the table is rejected;
   e. the samples that pass become children, pushed so that the first is popped first: in the
      order drawn, or with ``sample_order: consensus`` the most typical first (the samples whose
      end pose and predicted effect lie closest to the others', :func:`consensus_order`): one
      sample among M that strays from what the others agree on is the likeliest to miss;

   With ``use_effects`` off (the ablation *without effect model*) nothing is predicted to
   move: every entity stays where the first pictures show it.

3. when the stack empties (or the skeleton's ``max_expansions`` are spent), the skeleton fails
   at the deepest call none of whose samples passed, and its prefix up to that call goes to
   the proposer as failed.

The search ends when a skeleton is instantiated, the proposer has nothing left, or
``max_total_expansions`` are spent over all skeletons (a count, not a clock: the same problem
and seed give the same plan on any machine). Without a plan, the answer carries the best
partial one: the path that achieves the most goal atoms, found first (``Plan.partial``).

Nodes are identified by their path (calls and samples), so skeletons that share a prefix share
its nodes and its expansions: the tree written to the run folder is one tree over every
skeleton tried.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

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
    effect_collisions,
    follow,
    skeleton_record,
    skill_query,
    sweep_check,
    timed,
    to_demonstrated_start,
)
from caster_core.skills import pose_to_9d
from caster_planning.specs import StackDfsConfig

__all__ = ["StackDfsPlanner"]

NodePath = tuple[tuple[str, int], ...]
"""A search node: the (call key, sample index) pairs from the root; sample -1 a failed transit."""


@dataclass(frozen=True)
class _Child:
    path: NodePath
    state: PlanState
    step: PlannedSkill


@dataclass
class _Expansion:
    children: list[_Child]
    failed: bool  # no sample passed


class StackDfsPlanner:
    """Algorithm 1 (module docstring)."""

    def __init__(self, config: StackDfsConfig | None = None) -> None:
        self.config = config or StackDfsConfig()
        self.log = get_logger(plugin="stack_dfs")

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        """A plan for ``problem`` in ``scene`` with ``library``'s skills, skeletons from
        ``proposer`` (a SkeletonProposer), transits from ``transit`` (a TransitPlanner)."""
        unknown = [c.key for c in problem.skills if c not in library.grounding]
        if unknown:
            raise BadInputError(f"planner 'stack_dfs': the problem offers calls the library cannot run: {', '.join(unknown)}",
                                "build the problem from SkillLibrary.calls")
        search = _Search(self.config, problem, scene, library, transit, int(seed), self.log)
        started = time.perf_counter()
        failed: list[Skeleton] = []
        records: list[dict[str, object]] = []
        reason = f"no skeleton found in {self.config.max_skeletons} tried"
        for index in range(self.config.max_skeletons):
            if search.spent >= self.config.max_total_expansions:
                reason = f"the search budget ({self.config.max_total_expansions} expansions) is spent after {index} skeletons"
                break
            proposed = proposer.propose(problem, tuple(failed), 1)  # type: ignore[attr-defined]
            if not proposed:
                reason = f"the proposer has no skeleton left after {index} failed"
                break
            skeleton = tuple(proposed[0])
            self.log.info("skeleton", index=index, skeleton=format_skeleton(skeleton))
            steps, path, deepest, expansions = search.run(skeleton, index)
            if steps is not None:
                records.append(skeleton_record(index, skeleton, "found", expansions=expansions))
                return Plan(tuple(steps), tuple(records), search.nodes(), tuple(search.ids[path[:k]] for k in range(len(path) + 1)),
                            f"skeleton {index + 1} instantiated", round(time.perf_counter() - started, 3))
            prefix = skeleton[:deepest + 1]
            failed.append(prefix)
            records.append(skeleton_record(index, skeleton, "failed", failed_prefix=format_skeleton(prefix), expansions=expansions,
                                           why=search.why.get(prefix, "search budget spent")))
        done, path, steps = search.best
        return Plan((), tuple(records), search.nodes(), (), reason, round(time.perf_counter() - started, 3), partial=steps,
                    partial_solution=tuple(search.ids[path[:k]] for k in range(len(path) + 1)) if steps else ())


class _Search:
    """The search state shared by every skeleton of one plan() call: nodes by path, memoised
    expansions."""

    def __init__(self, config: StackDfsConfig, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary,
                 transit: object, seed: int, log: object) -> None:
        self.c, self.problem, self.scene, self.library, self.transit, self.seed, self.log = (
            config, problem, scene, library, transit, seed, log)
        self.kinematics = RobotKinematics.load(scene.robot)
        self.ids: dict[NodePath, int] = {}
        self._nodes: dict[int, SearchNode] = {}
        self._expansions: dict[tuple[NodePath, SkillCall], _Expansion] = {}
        self.why: dict[Skeleton, str] = {}
        self.spent = 0  # expansions computed over every skeleton (a memoised one is free)
        self.best: tuple[int, NodePath, tuple[PlannedSkill, ...]] = (0, (), ())  # goal atoms done, path, steps
        self._node((), None, 0, None, None, "open")

    def nodes(self) -> tuple[SearchNode, ...]:
        return tuple(self._nodes[i] for i in sorted(self._nodes))

    def _node(self, path: NodePath, parent: int | None, skeleton: int, call: str | None, sample: int | None, status: str,
              reason: str = "", predicted: dict[str, tuple[float, float, float]] | None = None) -> int:
        if path not in self.ids:
            self.ids[path] = len(self.ids)
            self._nodes[self.ids[path]] = SearchNode(self.ids[path], parent, skeleton, len(path), call, sample, status, reason,
                                                      predicted or {})
        return self.ids[path]

    def _mark(self, path: NodePath, status: str) -> None:
        i = self.ids[path]
        self._nodes[i] = replace(self._nodes[i], status=status)

    def run(self, skeleton: Skeleton, index: int) -> tuple[list[PlannedSkill] | None, NodePath, int, int]:
        """Search one skeleton: the steps and path found (None), the deepest failing depth and
        the expansions spent."""
        stack: list[tuple[NodePath, PlanState, tuple[PlannedSkill, ...]]] = [((), self.scene.start(), ())]
        expansions, deepest_failed, deepest_expanded = 0, -1, 0
        while stack:
            path, state, steps = stack.pop()
            depth = len(path)
            if depth == len(skeleton):
                self._mark(path, "goal")
                return list(steps), path, depth, expansions
            if expansions == self.c.max_expansions or self.spent >= self.c.max_total_expansions:
                break
            expansions += 1
            deepest_expanded = max(deepest_expanded, depth)
            call = skeleton[depth]
            expansion = self._expand(path, state, call, index)
            self._mark(path, "expanded")
            if expansion.failed:
                deepest_failed = max(deepest_failed, depth)
                self.why.setdefault(skeleton[:depth + 1], self._nodes[self.ids[path]].reason or "every sample rejected")
            for child in reversed(expansion.children):
                stack.append((child.path, child.state, steps + (child.step,)))
                self._consider(child.path, steps + (child.step,))
        return None, (), deepest_failed if deepest_failed >= 0 else deepest_expanded, expansions

    def _consider(self, path: NodePath, steps: tuple[PlannedSkill, ...]) -> None:
        """Keep ``steps`` as the best partial plan if they achieve more goal atoms than it."""
        done = sum(any(achieves(step.call, atom) for step in steps) for atom in self.problem.atoms)
        if done > self.best[0]:
            self.best = (done, path, steps)

    def _seed(self, path: NodePath, call: SkillCall) -> int:
        words = [self.seed, len(path), *(s for _, s in path), *(sum(map(ord, k)) for k, _ in path), sum(map(ord, call.key))]
        return int(np.random.SeedSequence(words).generate_state(1)[0] % (2**31))

    def _expand(self, path: NodePath, state: PlanState, call: SkillCall, index: int) -> _Expansion:
        memo = (path, call)
        if memo in self._expansions:
            return self._expansions[memo]
        self.spent += 1
        parent = self.ids[path]
        c, scene, library = self.c, self.scene, self.library
        entry = library.entry(call)
        start, transit_path, why = to_demonstrated_start(scene, library, self.kinematics, self.transit, state, call, c.transit_margin_m,
                                                         self._seed(path, call))
        if why:
            self._node(path + ((call.key, -1),), parent, index, call.key, None, "transit", why)
            result = _Expansion([], True)
            self._expansions[memo] = result
            self._nodes[parent] = replace(self._nodes[parent], reason=f"{call.key}: {why}")
            return result
        sweep = None if c.sweep_margin_m is None else sweep_check(scene, start, call, c.sweep_margin_m, c.sweep_predicted_allowance_m)
        query, X_WA = skill_query(scene, library, start, call)
        seed = self._seed(path, call)
        drawn = library.sampler.sample(query, c.samples_per_skill, seed)
        effects = library.effects.predict(query, c.samples_per_skill, seed) if c.use_effects else np.repeat(
            pose_to_9d(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))[None, None], c.samples_per_skill, axis=0
        ).repeat(len(call.entities), axis=1)
        if c.use_effects and c.keep_unmoved and "moved" in entry:
            still = [k for k, share in enumerate(entry["moved"]) if share < 0.5]
            effects = np.array(effects)
            effects[:, still] = pose_to_9d(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        duration = float(entry["mean_duration_s"])
        children: list[_Child] = []
        reasons: list[str] = []
        order = consensus_order(drawn, effects) if c.sample_order == "consensus" else range(c.samples_per_skill)
        for i in order:
            child_path = path + ((call.key, i),)
            candidate = follow(self.kinematics, scene.X_WB, X_WA, drawn[i], start.q, start.grip)
            if not candidate.ok:
                self._node(child_path, parent, index, call.key, i, "kinematics", "no IK along the path, or a joint-limit/branch jump")
                reasons.append("kinematics")
                continue
            if sweep is not None and not sweep.path_free(np.concatenate([start.q[None], candidate.q])):
                self._node(child_path, parent, index, call.key, i, "sweep", "the arm's path runs into the scene")
                reasons.append("sweep")
                continue
            after = after_effect(scene, start, call, effects[i], X_WA, candidate)
            moved = {e: tuple(float(v) for v in after.poses_W[e][:3, 3]) for e in call.entities
                     if e not in scene.fixed and not np.allclose(after.poses_W[e], start.poses_W[e], atol=1e-6)}
            hits = effect_collisions(scene, start, after, call, distance_m=c.collision_distance_m, min_points=c.collision_min_points,
                                    allowance_m=c.collision_allowance_m)
            if hits:
                self._node(child_path, parent, index, call.key, i, "collision", f"predicted effect collides with {', '.join(hits)}", moved)
                reasons.append(f"collision with {', '.join(hits)}")
                continue
            self._node(child_path, parent, index, call.key, i, "open", "", moved)
            step = PlannedSkill(call, library.grounding[call], i, transit_path, candidate.q, timed(candidate, start.q, duration, self.kinematics),
                                candidate.grip, {e: after.poses_W[e] for e in moved})
            children.append(_Child(child_path, after, step))
        if not children:
            counts = {r: reasons.count(r) for r in sorted(set(reasons))}
            summary = ", ".join(f"{n} x {r}" for r, n in counts.items())
            self._nodes[parent] = replace(self._nodes[parent], reason=f"{call.key}: every sample rejected ({summary})")
        self.log.debug("expanded", call=call.key, depth=len(path), passed=len(children), of=c.samples_per_skill)
        result = _Expansion(children, not children)
        self._expansions[memo] = result
        return result


def consensus_order(actions: np.ndarray, effects: np.ndarray) -> list[int]:
    """Sample indices, the most typical first: each sample's final TCP position ``(3,)`` and its
    predicted effect's translations ``(E, 3)`` (m, in ``A``) against the other samples', by the
    median distance to them (ties by index). ``actions`` ``(M, H, 10)``, ``effects`` ``(M, E, 9)``."""
    features = np.concatenate([actions[:, -1, :3], effects[:, :, :3].reshape(len(effects), -1)], axis=1)
    distance = np.linalg.norm(features[:, None, :] - features[None, :, :], axis=-1)
    typical = np.median(distance, axis=1)
    return sorted(range(len(features)), key=lambda i: (round(float(typical[i]), 9), i))
