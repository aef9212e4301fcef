"""Planning with learned skills: what a Planner is given, the steps it takes per skill, and
what it answers.

- :class:`SkillScene`: the scene at the start as the planner knows it: the robot, the
  entities' twin poses, their segmented points in the first pictures, the table.
- :class:`SkillLibrary`: the learned sampler and effect model, the skill table of
  ``skills.json``, and the grounding of the learned calls on this scene's entities (a skill
  learned on a movable object applies to every movable object of the same shape and mass:
  ``pick[mug_short]`` learned, ``pick[mug_short_2]`` offered).
- :class:`PlanState`: where the entities are predicted to be after the skills so far, and
  where the arm is.
- The steps (:func:`to_demonstrated_start`, :func:`skill_query`, :func:`follow`,
  :func:`after_effect`, :func:`effect_collisions`, :func:`transit_request`) that a planner composes; they are the
  same for every planner, so planners differ in search, not in physics.
- :class:`PlannedSkill` and :class:`Plan`: the answer, with the search tree
  (:class:`SearchNode`) the planner built.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.geometry import matrix_to_pose, matrix_to_quat, pose_to_matrix, quat_angle
from caster_core.kinematics import RobotKinematics
from caster_core.planning import Skeleton, SkillCall, format_skeleton
from caster_core.scene import initial_poses
from caster_core.skill_data import fuse_points
from caster_core.skill_execution import ik_path, retimed
from caster_core.skills import SkillQuery, actions_from_poses, pose_from_9d, poses_from_actions
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.transit import TransitPath, TransitRequest

__all__ = [
    "REJECTED", "Candidate", "Plan", "PlanState", "PlannedSkill", "SearchNode", "SkillLibrary", "SkillScene", "SweepCheck", "after_effect",
    "collision_world", "effect_collisions", "follow", "look_alikes", "skeleton_record", "skill_query", "sweep_check", "sweep_exempt", "timed",
    "to_demonstrated_start", "transit_request",
]

F = NDArray[np.float64]
Points = tuple[NDArray[np.float32], NDArray[np.int64]]


ROBOT_FILTER_M = 0.01
"""How far beyond its collision spheres a point still counts as the robot's own (m)."""


@dataclass(frozen=True)
class _RobotFilter:
    centres_W: F  # (K, 3)
    radii: F  # (K,)

    def covers(self, points: NDArray[np.float32]) -> NDArray[np.bool_]:
        """``(N,)`` whether each point lies inside a sphere."""
        if len(points) == 0:
            return np.zeros(0, bool)
        d2 = ((points.astype(np.float64)[:, None, :] - self.centres_W[None]) ** 2).sum(axis=-1)
        return np.any(d2 <= self.radii[None] ** 2, axis=1)


def _frozen_map(values: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(values))


@dataclass(frozen=True)
class SkillScene:
    """The scene at the start. ``poses_W`` every entity's ``X_WO`` ``(4, 4)``; ``fixed`` the
    entities that never move; ``attached`` a hinged entity's parent (a handle's door);
    ``table_z`` the table top's height (m) in ``W``; ``points`` for
    a tuple of entities their points ``float32 (N, 3)`` in ``W`` in the first pictures,
    segmented with just those entities' descriptions, and the entity index of each point;
    the arm at ``q_start`` ``(J,)`` with gripper command ``grip_start`` (home and open, unless
    pictured mid-task: :meth:`in_twin`)."""

    robot: str
    X_WB: F
    q_start: F
    poses_W: Mapping[str, F]
    fixed: frozenset[str]
    table_z: float
    points: Callable[[tuple[str, ...]], Points]
    attached: Mapping[str, str] = field(default_factory=dict)
    grip_start: float = 0.0

    @classmethod
    def of_task(cls, task: TaskSpec, twin: Any, segmenter: Any, *, max_points: int = 1024, seed: int = 0) -> SkillScene:
        """``task``'s scene loaded in ``twin``, pictured by every scene camera and segmented by
        ``segmenter`` with the task's descriptions (each entity tuple once, when first asked).
        Points on the robot itself (within :data:`ROBOT_FILTER_M` of its collision spheres at
        home, where the pictures show it) are dropped: a segmenter that takes the grey arm for
        a grey object would otherwise put an obstacle where the arm stands."""
        twin.load(task.scene)
        kinematics = RobotKinematics.load(task.scene.robot.name)
        return cls.in_twin(task, twin, segmenter, np.asarray(kinematics.home, float), initial_poses(task.scene),
                           max_points=max_points, seed=seed)

    @classmethod
    def in_twin(cls, task: TaskSpec, twin: Any, segmenter: Any, q: F, poses_W: Mapping[str, F], *, grip: float = 0.0,
                max_points: int = 1024, seed: int = 0) -> SkillScene:
        """The scene as ``twin`` shows it now, the arm at ``q`` ``(J,)`` with gripper command
        ``grip`` and the entities at ``poses_W`` (``X_WO`` ``(4, 4)``): pictured and segmented
        as :meth:`of_task` does, the robot's points dropped where it stands. ``q`` and ``grip``
        become ``q_start`` and ``grip_start``."""
        scene = task.scene
        views = [twin.render(camera.name) for camera in scene.cameras]
        descriptions = task.object_descriptions()
        memo: dict[tuple[str, ...], Points] = {}

        def points(entities: tuple[str, ...]) -> Points:
            if entities not in memo:
                wanted = {e: descriptions.get(e, e) for e in entities}
                masks = [segmenter.segment(view, wanted) for view in views]
                rng = np.random.default_rng([seed, *(sum(map(ord, e)) for e in entities)])
                found, labels = fuse_points(views, masks, entities, max_points, rng)
                keep = ~robot.covers(found)
                memo[entities] = found[keep], labels[keep]
            return memo[entities]

        q = np.asarray(q, float)
        X_WB = pose_to_matrix(np.asarray(scene.robot.base_pose, float))
        spheres = robot_spheres(scene.robot.name)
        robot = _RobotFilter(spheres.centres_W(q[None], X_WB)[0], spheres.radii + ROBOT_FILTER_M)
        return cls(robot=scene.robot.name, X_WB=X_WB, q_start=q, poses_W=dict(poses_W),
                   fixed=frozenset(o.name for o in scene.objects if o.fixed), table_z=float(scene.table.height), points=points,
                   attached={o.name: o.attached.parent for o in scene.objects if o.attached is not None}, grip_start=float(grip))

    @property
    def entities(self) -> tuple[str, ...]:
        return tuple(self.poses_W)

    def start(self) -> PlanState:
        """The state before any skill: entities where they are, the arm at ``q_start``, the
        gripper command ``grip_start`` (open unless pictured mid-grasp)."""
        kinematics = RobotKinematics.load(self.robot)
        return PlanState(poses_W=_frozen_map(self.poses_W), motions_W=_frozen_map({}), q=np.asarray(self.q_start, float),
                         X_WT=self.X_WB @ pose_to_matrix(kinematics.tcp_pose(self.q_start)), grip=float(self.grip_start))


def look_alikes(scene: SceneSpec) -> dict[str, tuple[str, ...]]:
    """Per movable object the movable objects of the same shape and mass (itself first)."""
    movable = [o for o in scene.objects if not o.fixed]
    return {o.name: (o.name, *(p.name for p in movable if p.name != o.name and p.shape == o.shape and p.mass_kg == o.mass_kg))
            for o in movable}


@dataclass(frozen=True)
class SkillLibrary:
    """Learned skills on a scene: ``sampler`` and ``effects`` (a SkillSampler and an
    EffectModel), ``skills`` the skill table (learned key -> ``examples``, ``entities``,
    ``mean_duration_s``, ``start_W``, ``moved``: :func:`caster_core.skill_execution.skill_table`), ``grounding`` scene call -> the learned key it runs."""

    sampler: Any
    effects: Any
    skills: Mapping[str, Mapping[str, Any]]
    grounding: Mapping[SkillCall, str]

    @classmethod
    def on(cls, scene: SceneSpec, sampler: Any, effects: Any, skills: Mapping[str, Mapping[str, Any]]) -> SkillLibrary:
        """Every learned call with each movable entity replaced by any look-alike
        (:func:`look_alikes`) in the scene, no entity twice; fixed entities (the anchors a
        skill was shown on) stay themselves. A learned call on an entity the scene lacks is
        not offered."""
        alikes = look_alikes(scene)
        names = set(scene.object_names())
        grounding: dict[SkillCall, str] = {}
        for key in sorted(skills):
            learned = SkillCall.parse(key)
            options: list[tuple[str, ...]] = [()]
            for entity in learned.entities:
                choices = alikes.get(entity, (entity,) if entity in names else ())
                options = [o + (c,) for o in options for c in choices if c not in o]
            for entities in options:
                grounding.setdefault(SkillCall(learned.name, entities), key)
        return cls(sampler, effects, _frozen_map(skills), _frozen_map(grounding))

    @property
    def calls(self) -> tuple[SkillCall, ...]:
        return tuple(sorted(self.grounding))

    def entry(self, call: SkillCall) -> Mapping[str, Any]:
        return self.skills[self.grounding[call]]


@dataclass(frozen=True)
class PlanState:
    """After the skills so far: ``poses_W`` every entity's predicted ``X_WO`` ``(4, 4)``,
    ``motions_W`` the predicted ``W`` motion ``(4, 4)`` of each moved entity since the start
    (applied to its first-picture points), the arm's joints ``q`` ``(J,)``, TCP ``X_WT``
    ``(4, 4)`` and gripper command ``grip`` (0 open, 1 closed)."""

    poses_W: Mapping[str, F]
    motions_W: Mapping[str, F]
    q: F
    X_WT: F
    grip: float

    def points_W(self, scene: SkillScene, entities: tuple[str, ...], *, whole: bool = False) -> Points:
        """``entities``' first-picture points moved by their predicted motions: segmented
        with just their descriptions (what a skill is asked about, as it was trained), or,
        ``whole``, taken from the segmentation of every entity at once, where each pixel
        went to one entity only (what collisions are checked against: segmented alone, a
        description may claim a look-alike's pixels)."""
        if whole:
            every, every_labels = scene.points(scene.entities)
            index = {e: k for k, e in enumerate(scene.entities)}
            keep = np.isin(every_labels, [index[e] for e in entities])
            remap = np.full(len(scene.entities), -1, np.int64)
            remap[[index[e] for e in entities]] = np.arange(len(entities))
            points, labels = every[keep], remap[every_labels[keep]]
        else:
            points, labels = scene.points(entities)
        points = points.astype(np.float64)
        for k, entity in enumerate(entities):
            if entity in self.motions_W:
                M = self.motions_W[entity]
                points[labels == k] = points[labels == k] @ M[:3, :3].T + M[:3, 3]
        return points.astype(np.float32), labels


def skill_query(scene: SkillScene, library: SkillLibrary, state: PlanState, call: SkillCall) -> tuple[SkillQuery, F]:
    """What the sampler and effect model are asked for ``call`` in ``state``, and the anchor
    frame ``X_WA`` ``(4, 4)`` (the anchor's predicted pose)."""
    points_W, labels = state.points_W(scene, call.entities)
    X_WA = state.poses_W[call.anchor]
    X_AW = np.linalg.inv(X_WA)
    points_A = (points_W.astype(float) @ X_AW[:3, :3].T + X_AW[:3, 3]).astype(np.float32)
    if len(points_A) == 0:
        points_A, labels = np.zeros((1, 3), np.float32), np.zeros(1, np.int64)
    start = actions_from_poses(matrix_to_pose(X_AW @ state.X_WT), state.grip)
    return SkillQuery(library.grounding[call], points_A, labels, start), X_WA


@dataclass(frozen=True)
class Candidate:
    """One sampled trajectory followed by the arm: joint path ``q`` ``(N, J)``, where each row
    lies in waypoint units ``along`` ``(N,)``, gripper command per row ``grip`` ``(N,)``, TCP
    waypoints ``X_WT`` ``(H, 4, 4)``; ``ok`` whether it passes the kinematic check."""

    q: F
    along: F
    grip: F
    X_WT: F
    ok: bool


def follow(kinematics: RobotKinematics, X_WB: F, X_WA: F, actions: F, q_from: F, grip_from: float) -> Candidate:
    """``actions`` ``(H, 10)`` (in ``A``) followed from ``q_from`` along the straight Cartesian
    path (:func:`caster_core.skill_execution.ik_path`)."""
    X_AT, grip = poses_from_actions(actions)
    X_WT = np.einsum("ij,tjk->tik", X_WA, np.stack([pose_to_matrix(p) for p in X_AT]))
    q, along, ok = ik_path(kinematics, X_WB, X_WT, q_from)
    grip_path = np.interp(along, np.arange(-1, len(grip)), np.concatenate([[grip_from], grip]))
    return Candidate(q, along, grip_path, X_WT, ok)


def after_effect(scene: SkillScene, state: PlanState, call: SkillCall, effect: F, X_WA: F, candidate: Candidate) -> PlanState:
    """The state after ``call``: each movable entity moved by its ``effect`` row ``(E, 9)``
    (a rigid motion in ``A``), with what hangs on it by a hinge (a door's handle) unless the
    call moves that itself; the arm at the candidate's end."""
    X_AW = np.linalg.inv(X_WA)
    poses, motions = dict(state.poses_W), dict(state.motions_W)
    moves: dict[str, F] = {}
    for k, entity in enumerate(call.entities):
        if entity not in scene.fixed:
            moves[entity] = X_WA @ pose_to_matrix(pose_from_9d(effect[k])) @ X_AW
    carried = list(moves)
    while carried:
        parent = carried.pop()
        for child, hinge_parent in scene.attached.items():
            if hinge_parent == parent and child not in moves and child not in scene.fixed:
                moves[child] = moves[parent]
                carried.append(child)
    for entity, motion in moves.items():
        poses[entity] = motion @ poses[entity]
        motions[entity] = motion @ motions.get(entity, np.eye(4))
    return PlanState(_frozen_map(poses), _frozen_map(motions), candidate.q[-1], candidate.X_WT[-1], float(candidate.grip[-1]))


def effect_collisions(scene: SkillScene, before: PlanState, after: PlanState, call: SkillCall, *, distance_m: float = 0.005,
                      min_points: int = 5, below_table_m: float = 0.01, allowance_m: float = 0.0) -> tuple[str, ...]:
    """What the entities ``call`` moved run into in ``after``: each other movable entity (not
    the call's own; fixed parts are exempt as in :func:`sweep_exempt`) that at least ``min_points`` of the moved entities' points come within
    ``distance_m`` of, having been farther in ``before``, and ``table`` where that many sink
    ``below_table_m`` under its top, having been above. Only new contacts count: what
    touched before the skill (a mug on the table, a segment that spilled onto its
    neighbour) is not the effect's doing. Points are the first pictures' (the whole scene's
    segmentation) moved by the predicted motions, so an entity sees only its visible
    surface: two predicted objects in one place overlap there. With ``allowance_m``, a
    contact that the moved entities' points shifted that far along any axis (six shifts) no
    longer make is not counted: the predicted place is off by about that much, and only an
    overlap deeper than the prediction's error is sure."""
    moved = tuple(e for e in call.entities if e not in scene.fixed
                  and not np.allclose(after.poses_W[e], before.poses_W[e], atol=1e-6))
    if not moved:
        return ()
    exempt = sweep_exempt(scene, call)
    others = tuple(e for e in scene.entities if e not in exempt)
    rest, rest_labels = after.points_W(scene, others, whole=True)
    was, _ = before.points_W(scene, moved, whole=True)
    mine, _ = after.points_W(scene, moved, whole=True)
    was, mine, rest = was.astype(np.float64), mine.astype(np.float64), rest.astype(np.float64)
    hits: set[str] = set()
    floor = scene.table_z - below_table_m
    if int(((mine[:, 2] < floor) & (was[:, 2] >= floor)).sum()) >= min_points:
        hits.add("table")
    shifts = [np.zeros(3)] + [sign * allowance_m * axis for axis in np.eye(3) for sign in (1.0, -1.0)] if allowance_m > 0 else [np.zeros(3)]
    for k in np.unique(rest_labels):
        theirs = rest[rest_labels == k]
        away = ~_near(was, theirs, distance_m)
        if all(int((_near(mine + shift, theirs, distance_m) & away).sum()) >= min_points for shift in shifts):
            hits.add(others[int(k)])
    return tuple(sorted(hits))


def _near(points: F, others: F, distance_m: float) -> NDArray[np.bool_]:
    """``(N,)`` whether each of ``points`` ``(N, 3)`` lies within ``distance_m`` of any of ``others``."""
    close = np.zeros(len(points), bool)
    if not len(points) or not len(others):
        return close
    lo, hi = points.min(axis=0) - distance_m, points.max(axis=0) + distance_m
    others = others[np.all((others >= lo) & (others <= hi), axis=1)]
    for start in range(0, len(others), 256):
        d2 = ((points[:, None, :] - others[None, start:start + 256, :]) ** 2).sum(axis=-1)
        close |= d2.min(axis=1) <= distance_m ** 2
    return close


def collision_world(scene: SkillScene, state: PlanState, margin_m: float, without: tuple[str, ...] = (), *,
                    table: bool = True) -> CollisionWorld:
    """The arm's world in ``state``: every entity's predicted points but ``without``'s, and
    the table (unless ``table`` is off). Points the arm overlaps where it stands (within ``margin_m`` +
    :data:`ROBOT_FILTER_M` of its spheres at ``state.q``) are left out: it is there already,
    its hand at what it holds or just let go of."""
    points, _ = state.points_W(scene, tuple(e for e in scene.entities if e not in without), whole=True)
    spheres = robot_spheres(scene.robot)
    here = _RobotFilter(spheres.centres_W(np.asarray(state.q, float)[None], scene.X_WB)[0], spheres.radii + margin_m + ROBOT_FILTER_M)
    return CollisionWorld(robot=scene.robot, X_WB=scene.X_WB, points_W=points[~here.covers(points)].astype(np.float64),
                          table_z=scene.table_z if table else None, margin_m=margin_m)


def transit_request(scene: SkillScene, state: PlanState, q_to: F, margin_m: float) -> TransitRequest:
    """Move from ``state.q`` to ``q_to`` clear of every entity (:func:`collision_world`)."""
    return TransitRequest(state.q, q_to, collision_world(scene, state, margin_m))


def to_demonstrated_start(scene: SkillScene, library: SkillLibrary, kinematics: RobotKinematics, transit: Any, state: PlanState,
                          call: SkillCall, margin_m: float, seed: int) -> tuple[PlanState, TransitPath | None, str]:
    """Where ``call`` starts from ``state``. A skill whose demonstrations all started from one
    TCP pose (``start_W`` of its skill table: a pick from home) starts there when the hand is
    empty and elsewhere: the arm gets there by ``transit`` (a TransitPlanner), clear of every
    entity's predicted points and the table (:func:`transit_request`). Returns the state the
    skill starts from, the transit (None where none is needed) and, where the start cannot be
    reached, why in words (the state then unchanged)."""
    start_W = library.entry(call).get("start_W")
    if start_W is None or state.grip >= 0.5:
        return state, None, ""
    X_WT_start = pose_to_matrix(np.asarray(start_W, float))
    if _close(state.X_WT, X_WT_start):
        return state, None, ""
    ik = kinematics.solve_ik(matrix_to_pose(np.linalg.inv(scene.X_WB) @ X_WT_start)[None], scene.q_start)
    if not bool(np.all(ik.success)):
        return state, None, "no IK for the demonstrated start"
    path = transit.plan([transit_request(scene, state, ik.q[0], margin_m)], seed)[0]
    if path is None:
        return state, None, "no collision-free transit to the demonstrated start"
    return PlanState(state.poses_W, state.motions_W, np.asarray(ik.q[0], float), X_WT_start, state.grip), path, ""


def _close(X_a: F, X_b: F, metres: float = 0.01, radians: float = 0.05) -> bool:
    return (float(np.linalg.norm(X_a[:3, 3] - X_b[:3, 3])) <= metres
            and quat_angle(matrix_to_quat(X_a[:3, :3]), matrix_to_quat(X_b[:3, :3])) <= radians)


@dataclass(frozen=True)
class SweepCheck:
    """What a sampled skill's arm must stay clear of: the collision worlds of
    :func:`sweep_check`, each with its own clearance."""

    worlds: tuple[CollisionWorld, ...]

    def path_free(self, q: F) -> bool:
        """Whether the joint-linear path through the rows of ``q`` ``(N, J)`` rad is free in every world."""
        return all(world.path_free(q) for world in self.worlds)


def sweep_check(scene: SkillScene, state: PlanState, call: SkillCall, margin_m: float, predicted_allowance_m: float = 0.0) -> SweepCheck:
    """The entities ``call``'s arm may not touch in ``state`` (all but :func:`sweep_exempt`'s),
    kept ``margin_m`` from; those among them that only a predicted effect put
    where they are (``state.motions_W``) ``predicted_allowance_m`` less: their points are the
    effect model's guess, off by a centimetre or more, so a sample that grazes them may well
    clear them (the spheres are already 1-2 cm larger than the links). The table is exempt
    as the fixed parts are (:func:`sweep_exempt`): every demonstration moved as close to it
    as the skill's samples do, and the spheres round a fingertip at a block's foot to below
    the top."""
    exempt = sweep_exempt(scene, call)
    predicted = tuple(e for e in scene.entities if e in state.motions_W and e not in exempt) if predicted_allowance_m > 0 else ()
    worlds = [collision_world(scene, state, margin_m, without=exempt + predicted, table=False)]
    if predicted:
        rest = tuple(e for e in scene.entities if e not in predicted)
        worlds.append(collision_world(scene, state, margin_m - predicted_allowance_m, without=rest, table=False))
    return SweepCheck(tuple(worlds))


def sweep_exempt(scene: SkillScene, call: SkillCall) -> tuple[str, ...]:
    """What a skill's arm may touch: the call's own entities (what it reaches for, holds or
    puts down) and the fixed parts. Fixed parts, because every demonstration of the skill
    moved the same way around them, in the anchor's frame, so a sample keeps to them as well
    as the skill was learned; movable things stand elsewhere in every layout (a closed door,
    another mug) and a sample knows nothing of them."""
    return tuple(call.entities) + tuple(sorted(scene.fixed - set(call.entities)))


@dataclass(frozen=True)
class PlannedSkill:
    """One instantiated skill call: ``learned`` the key it runs, ``sample`` the index of the
    sampled trajectory taken, ``transit`` the path to its demonstrated start (None where it
    starts where the previous skill ended), ``q`` ``(N, J)`` its joint path at ``times_s``
    ``(N,)`` (s from its start, after the transit), ``grip`` ``(N,)``, and ``predicted`` the
    moved entities' predicted ``X_WO`` ``(4, 4)`` after it."""

    call: SkillCall
    learned: str
    sample: int
    transit: TransitPath | None
    q: F
    times_s: F
    grip: F
    predicted: Mapping[str, F]


def timed(candidate: Candidate, q_from: F, duration_s: float, kinematics: RobotKinematics) -> F:
    """The candidate's times ``(N,)`` (s from its start): waypoints over the skill's mean
    demonstrated duration, slower where a joint would pass its speed limit."""
    return retimed(candidate.q, candidate.along, q_from, duration_s / candidate.X_WT.shape[0], kinematics.velocity_limits)


REJECTED = ("kinematics", "sweep", "transit", "collision")
"""The statuses of a rejected search node."""


@dataclass(frozen=True)
class SearchNode:
    """One node of a planner's search tree: ``skeleton`` the index of the skeleton it belongs
    to, ``depth`` how many calls its state has done (the root 0), ``call``/``sample`` what got
    it there, ``status`` one of ``expanded``, ``open`` (never expanded), ``kinematics``,
    ``sweep`` (the arm's path hits something), ``transit``, ``collision`` (the predicted effect
    collides; rejected, ``reason`` says why), ``goal`` (a complete plan);
    ``predicted`` the moved entities' predicted positions (m, in ``W``)."""

    id: int
    parent: int | None
    skeleton: int
    depth: int
    call: str | None
    sample: int | None
    status: str
    reason: str = ""
    predicted: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "parent": self.parent, "skeleton": self.skeleton, "depth": self.depth, "call": self.call,
                "sample": self.sample, "status": self.status, "reason": self.reason,
                "predicted": {k: list(v) for k, v in self.predicted.items()}}


@dataclass(frozen=True)
class Plan:
    """A planner's answer: ``steps`` the instantiated skills (empty where none was found),
    ``skeletons`` every skeleton tried in order with its outcome (``found``, or the failed
    prefix), ``tree`` the search nodes, ``solution`` the node ids of the plan's path, and
    ``reason`` in words. Without a plan, ``partial`` may hold the best partial one (the steps
    that achieve the most goal atoms) and ``partial_solution`` its node ids."""

    steps: tuple[PlannedSkill, ...]
    skeletons: tuple[Mapping[str, Any], ...]
    tree: tuple[SearchNode, ...]
    solution: tuple[int, ...]
    reason: str
    wall_s: float
    partial: tuple[PlannedSkill, ...] = ()
    partial_solution: tuple[int, ...] = ()

    @property
    def found(self) -> bool:
        return bool(self.steps)

    def rejections(self) -> dict[str, int]:
        """How many search nodes each cause of :data:`REJECTED` rejected."""
        return {status: sum(1 for n in self.tree if n.status == status) for status in REJECTED}

    def to_json(self) -> dict[str, Any]:
        return {"found": self.found, "reason": self.reason, "wall_s": self.wall_s,
                "skeleton": format_skeleton([s.call for s in self.steps]) if self.steps else None,
                "steps": [{"call": s.call.key, "learned": s.learned, "sample": s.sample,
                           "transit_s": s.transit.duration_s if s.transit else None, "duration_s": float(s.times_s[-1])}
                          for s in self.steps],
                "partial": format_skeleton([s.call for s in self.partial]) if self.partial else None,
                "partial_solution": list(self.partial_solution),
                "skeletons": [dict(s) for s in self.skeletons], "solution": list(self.solution),
                "tree": [n.to_json() for n in self.tree]}


def skeleton_record(index: int, skeleton: Skeleton, outcome: str, **extra: Any) -> dict[str, Any]:
    return {"index": index, "skeleton": format_skeleton(skeleton), "outcome": outcome, **extra}

