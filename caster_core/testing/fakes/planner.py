"""Fakes for planning with learned skills, named as fakes: a table world built in code, scripted
skills for it, and an honest greedy Planner.

The world (:func:`fake_block_world`): the Panda at home over a table; a 4 cm ``block`` on it;
two fixed pads, ``pad_a`` with a ``crate`` standing on it and ``pad_b`` free; ``pad_far`` 0.95 m
in front, beyond the arm's reach. Each entity is a cube of points. Skills: ``pick[block]`` (down onto the
block, close) and ``place[block,PAD]`` (over the pad, down, open), scripted in the anchor's
frame with seeded noise (:class:`FakeScriptedSkills`, sampler and effect model in one: the
place moves the block's centroid onto the pad). Placing on ``pad_a`` puts the block into the
crate: a planner must see that in the predicted effect and take ``pad_b``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import matrix_to_pose, pose_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.planning import PlanningProblem, SkillCall, format_skeleton
from caster_core.plugin import Kind, PluginSpec
from caster_core.skill_planning import (
    Plan,
    PlannedSkill,
    SearchNode,
    SkillLibrary,
    SkillScene,
    after_effect,
    effect_collisions,
    follow,
    skeleton_record,
    skill_query,
    timed,
)
from caster_core.skills import SkillQuery, actions_from_poses, pose_to_9d, poses_from_actions
from caster_core.specs import PluginConfig

__all__ = ["FAKE_PLANNER", "FakeGreedyPlanner", "FakeScriptedSkills", "block_problem", "fake_block_world"]

F = NDArray[np.float64]

POSITIONS = {"block": (0.45, -0.15, 0.02), "pad_a": (0.5, 0.15, 0.0), "crate": (0.5, 0.15, 0.025), "pad_b": (0.4, 0.25, 0.0),
             "pad_far": (0.95, -0.15, 0.0)}
"""Where each entity's frame is in W (m); a pad's frame lies on the table top, its points under it."""
SIZES = {"block": 0.04, "pad_a": 0.08, "crate": 0.04, "pad_b": 0.08, "pad_far": 0.08}
FIXED = frozenset({"pad_a", "pad_b", "pad_far"})
DESCRIPTIONS = {"block": "a red block", "crate": "a wooden crate", "pad_a": "the left pad", "pad_b": "the right pad",
                "pad_far": "a pad out of reach"}
SKILL_TABLE = {key: {"examples": 1, "entities": list(SkillCall.parse(key).entities), "mean_duration_s": 2.0, "start_W": None}
               for key in ("pick[block]", "place[block,pad_a]", "place[block,pad_b]", "place[block,pad_far]")}


def _cube(centre: Sequence[float], size: float, per_side: int = 5) -> F:
    axis = np.linspace(-0.5 * size, 0.5 * size, per_side)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    shell = np.abs(grid).max(axis=1) >= 0.5 * size - 1e-9
    return grid[shell] + np.asarray(centre, float)


class FakeScriptedSkills:
    """Sampler and effect model of the block world's skills, scripted in the anchor frame
    (module docstring); every sample gets its own seeded 2 mm noise on the waypoints."""

    def skills(self) -> tuple[str, ...]:
        return tuple(sorted(SKILL_TABLE))

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        X_AT, _ = poses_from_actions(query.start[None])
        start = pose_to_matrix(X_AT[0])
        call = SkillCall.parse(query.skill)
        heights = (0.12, 0.03) if call.name == "pick" else (0.16, 0.07)
        grips = (0.0, 1.0) if call.name == "pick" else (1.0, 0.0)
        rows = []
        for k, t in enumerate(np.linspace(0.0, 1.0, 8)):
            X = start.copy()
            above = np.array([0.0, 0.0, heights[0]])
            X[:3, 3] = (1 - t) * start[:3, 3] + t * above if k < 6 else np.array([0.0, 0.0, heights[0] + (heights[1] - heights[0]) * (k - 5) / 2])
            rows.append(actions_from_poses(matrix_to_pose(X), grips[0] if k < 7 else grips[1]))
        rows = np.stack(rows)
        out = np.repeat(rows[None], num_samples, axis=0)
        out[:, 1:, :3] += np.random.default_rng(seed).normal(0.0, 0.002, size=out[:, 1:, :3].shape)
        return out

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        call = SkillCall.parse(query.skill)
        rows = np.zeros((len(call.entities), 9))
        rows[:] = pose_to_9d(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        if call.name == "place":
            block = query.points[query.point_entity == 0].astype(float)
            rows[0, :3] = np.array([0.0, 0.0, 0.5 * SIZES["block"] + 0.005]) - block.mean(axis=0)
        return np.repeat(rows[None], num_samples, axis=0)


@cache
def fake_block_world() -> tuple[SkillScene, SkillLibrary]:
    """The block world's scene and library (module docstring), built once."""
    poses = {}
    for name, at in POSITIONS.items():
        X = np.eye(4)
        X[:3, 3] = at
        poses[name] = X
    clouds = {name: _cube(np.asarray(POSITIONS[name]) - (0.0, 0.0, 0.5 * SIZES[name] if name in FIXED else 0.0), SIZES[name])
              for name in POSITIONS}

    def points(entities: tuple[str, ...]) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        found = [clouds[e] for e in entities]
        return (np.concatenate(found).astype(np.float32) if found else np.zeros((0, 3), np.float32),
                np.concatenate([np.full(len(c), k, np.int64) for k, c in enumerate(found)]) if found else np.zeros(0, np.int64))

    kinematics = RobotKinematics.load("panda")
    scene = SkillScene(robot="panda", X_WB=np.eye(4), q_start=np.asarray(kinematics.home, float), poses_W=poses, fixed=FIXED,
                       table_z=0.0, points=points)
    skills = FakeScriptedSkills()
    grounding = {SkillCall.parse(key): key for key in SKILL_TABLE}
    return scene, SkillLibrary(skills, skills, SKILL_TABLE, grounding)


def block_problem(goal: str = "put(block, ?)") -> PlanningProblem:
    """A goal in the block world with every skill of its library (``pad_far`` left out unless named)."""
    _, library = fake_block_world()
    calls = tuple(c for c in library.calls if "pad_far" not in c.entities or "pad_far" in goal)
    return PlanningProblem(goal, calls, DESCRIPTIONS)


class FakeGreedyPlanner:
    """Per proposed skeleton, per call, the first of ``samples`` sampled trajectories that
    passes the transition check and whose predicted effect collides with nothing; a call
    without one fails the skeleton at that call (no backtracking to earlier samples)."""

    samples = 2

    def __init__(self, config: PluginConfig | None = None) -> None:
        self.config = config

    def _seed(self, seed: int, depth: int) -> int:
        return seed * 1000 + depth

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: object, transit: object,
             seed: int) -> Plan:
        kinematics = RobotKinematics.load(scene.robot)
        nodes = [SearchNode(0, None, 0, 0, None, None, "expanded")]
        failed: list[tuple[SkillCall, ...]] = []
        records: list[Mapping[str, object]] = []
        for index in range(8):
            proposed = proposer.propose(problem, tuple(failed), 1)  # type: ignore[attr-defined]
            if not proposed:
                break
            skeleton = proposed[0]
            state, parent, steps, path = scene.start(), 0, [], [0]
            for depth, call in enumerate(skeleton):
                query, X_WA = skill_query(scene, library, state, call)
                drawn = library.sampler.sample(query, self.samples, self._seed(seed, depth))
                effects = library.effects.predict(query, self.samples, self._seed(seed, depth))
                taken = None
                for i in range(self.samples):
                    candidate = follow(kinematics, scene.X_WB, X_WA, drawn[i], state.q, state.grip)
                    if not candidate.ok:
                        nodes.append(SearchNode(len(nodes), parent, index, depth + 1, call.key, i, "kinematics", "no IK"))
                        continue
                    after = after_effect(scene, state, call, effects[i], X_WA, candidate)
                    hits = effect_collisions(scene, state, after, call)
                    if hits:
                        nodes.append(SearchNode(len(nodes), parent, index, depth + 1, call.key, i, "collision", ", ".join(hits)))
                        continue
                    taken = (i, candidate, after)
                    break
                if taken is None:
                    break
                i, candidate, after = taken
                nodes.append(SearchNode(len(nodes), parent, index, depth + 1, call.key, i, "expanded"))
                parent = nodes[-1].id
                path.append(parent)
                steps.append(PlannedSkill(call, library.grounding[call], i, None, candidate.q,
                                          timed(candidate, state.q, float(library.entry(call)["mean_duration_s"]), kinematics),
                                          candidate.grip, {e: after.poses_W[e] for e in call.entities if e not in scene.fixed}))
                state = after
            if len(steps) == len(skeleton):
                nodes[path[-1]] = SearchNode(path[-1], nodes[path[-1]].parent, index, len(skeleton), skeleton[-1].key,
                                             nodes[path[-1]].sample, "goal")
                records.append(skeleton_record(index, skeleton, "found"))
                return Plan(tuple(steps), tuple(records), tuple(nodes), tuple(path), "found", 0.0)
            prefix = skeleton[:len(steps) + 1]
            failed.append(prefix)
            records.append(skeleton_record(index, skeleton, "failed", failed_prefix=format_skeleton(prefix)))
        return Plan((), tuple(records), tuple(nodes), (), f"no skeleton instantiated ({len(records)} tried)", 0.0)


FAKE_PLANNER = PluginSpec(
    kind=Kind.PLANNER,
    name="fake_planner",
    factory=FakeGreedyPlanner,
    capabilities=frozenset({"effect_checks"}),
    summary="Fake: greedy first-passing sample per call, skeletons in turn (tests only).",
)
