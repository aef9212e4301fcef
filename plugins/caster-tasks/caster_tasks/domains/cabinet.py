"""The ``cabinet`` domain: a cabinet with a hinged door; what is inside can only be fetched
once the door is open.

Geometry. The cabinet is a fixed box with a floor, a roof, two side walls and a back wall,
open at the front (a :class:`~caster_core.scene.BasketShape` turned on its back, its open top
facing the robot). A door (a box panel) closes the opening, hinged about a vertical axis at
one side edge (``DOOR_RANGE_RAD``, 0 = shut, damped: it stays where it is left); a handle (a
small box on the door's outside near its free edge, its top level with the door's, hinged to
the door with a range of +-5 mrad) is what the hand pulls. Things (``block``, ``can``,
``block_2``) stand on the cabinet's floor; a tray (``tray``) stands on the table beside the
cabinet's front corner, on the side away from the hinge (out of the door's swing). With the
door shut nothing inside can be reached: walls, roof and door enclose it. That is a fact of
the scene, not a rule in the code (the twin shows it: a script that skips the opening meets
the door and leaves the thing where it is).

Frames. The cabinet's frame ``K`` has its origin on the table at the centre of the cabinet's
footprint, x into the cabinet (from the opening to the back wall), y to the left of someone
looking into the opening (the robot's left at yaw 0), z up; ``X_WK`` is a turn about world z
by the cabinet's yaw (0: the opening faces the robot, -x). The scene's ``cabinet`` object is
the basket, whose own frame ``B`` has x up and z out of the opening (:data:`X_KB`;
:func:`cabinet_frame` reads ``X_WK`` off the scene). The door and the handle have ``K``'s axes
at angle 0; a thing's frame has z up.

Variants (:data:`VARIANTS`): ``sc`` new configurations (the cabinet moved and turned a little,
the hinge on either side, the block and the tray placed at random), ``gc`` geometric
constraints (the cabinet at the table's side, turned towards the robot, the door opening
towards the table's edge, and a box, ``obstacle``, beside the cabinet just beyond the open
door), ``lh`` long horizon (``sc`` with two or three things inside: ``block`` and ``can`` side
by side in front, ``block_2`` behind them).

Goals: ``fetch(THING, TARGET)``, several joined by ``&`` as :mod:`caster_core.planning` writes
goals (``fetch(block, tray) & fetch(can, tray)``; the script fetches them in the order
written); each thing ends upright in the tray. The door being open is not part of the goal;
it is needed.

The scripted teleoperator (:func:`fetch_script`) opens the door, then fetches each thing in
turn: a top grasp of the handle, the door pulled open along its arc about the hinge (the hand
turning with it), release, up; over the door's top edge to above the place in front of the
opening, where the wrist turns over (a move in joint space) into a level front grasp; per thing
in front of it, in under the roof, close, up a little, out, to the tray, down, open, back.
Nothing welds: friction grasps hold the handle and the things.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import SkillSegment
from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_quat, pose_to_matrix, quat_from_rotvec, quat_multiply, rotvec_from_quat
from caster_core.kinematics import RobotKinematics
from caster_core.planning import SymbolicDomain, parse_goal
from caster_core.scene import (
    BasketShape,
    BoxShape,
    CameraSpec,
    CylinderShape,
    HingeSpec,
    ObjectSpec,
    SceneSpec,
    TableSpec,
    TrayShape,
    initial_poses,
)
from caster_core.specs import ClockSpec, ConstraintsSpec, EmptyConfig, TaskSpec
from caster_tasks.domains import check_variant
from caster_tasks.references import GRIPPER_RAMP_S, HOME_TCP_AXES, Script, Segment, SlerpScript, home_tcp, script_trajectory

F = NDArray[np.float64]

VARIANTS = ("sc", "gc", "lh")

WALL_M = 0.012
"""Thickness of the cabinet's walls, roof and floor (m)."""
INNER_M = (0.17, 0.35, 0.20)
"""The cabinet's cavity: height, width (along ``K`` y) and depth (along ``K`` x) (m)."""
OUTER_M = (INNER_M[2] + WALL_M, INNER_M[1] + 2 * WALL_M, INNER_M[0] + 2 * WALL_M)
"""The cabinet's outer extents along ``K`` x (depth), y (width), z (height) (m)."""
DOOR_THICKNESS_M = 0.014
"""The door panel's thickness (m)."""
DOOR_GAP_M = 0.002
"""Gap between the cabinet's front edges and the shut door's inside (m)."""
DOOR_LIFT_M = 0.006
"""Gap between the door's bottom edge and the table (m)."""
DOOR_RANGE_RAD = (0.0, 1.75)
"""The door's hinge range (rad): 0 shut, opening outwards only."""
DOOR_DAMPING = 0.2
"""Viscous damping of the door's hinge (N m s/rad): an opened door stays where it is left."""
HANDLE_SIZE_M = (0.035, 0.022, 0.08)
"""The handle box along the door's normal, along the door and upright (m)."""
HANDLE_FROM_EDGE_M = 0.06
"""The handle's centre from the door's free edge (m)."""

THINGS = {  # name -> (shape, mass (kg), rgba)
    "block": (BoxShape(type="box", size=(0.045, 0.045, 0.09)), 0.15, (0.85, 0.25, 0.2, 1.0)),
    "can": (CylinderShape(type="cylinder", radius=0.023, height=0.09), 0.15, (0.2, 0.45, 0.85, 1.0)),
    "block_2": (BoxShape(type="box", size=(0.045, 0.045, 0.09)), 0.15, (0.9, 0.7, 0.2, 1.0)),
}
"""The things that can be inside, in the order ``lh`` adds them."""
TRAY = TrayShape(type="tray", size=(0.24, 0.14), height=0.02, thickness=0.004)
"""The tray; its long side along its own x."""
TARGETS = ("tray",)
"""Where things can be fetched to."""
DESCRIPTIONS = {
    "cabinet": "the white cabinet", "door": "the wooden door of the cabinet", "handle": "the black handle on the cabinet's door",
    "tray": "the flat grey tray", "obstacle": "the green box", "block": "the red block", "can": "the blue can",
    "block_2": "the yellow block",
}
SPOT_SPACING_M = 0.075
"""Distance between the places of several things in the tray, along its long side (m)."""
SPOT_APPROACH_M = 0.07
"""The hand comes to a place in the tray from this far in front of it (m, along the cabinet's -x)."""


def _yaw_matrix(yaw: float) -> F:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose7(X: F) -> tuple[float, ...]:
    return (*(float(v) for v in X[:3, 3]), *(float(v) for v in matrix_to_quat(X[:3, :3])))


def _frame(position: F | list[float], R: F) -> F:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = position
    return X


R_KB = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""The basket's axes in ``K`` (columns): x up, y along ``K`` y, z out of the opening (``K`` -x)."""
X_KB = _frame([0.0, 0.0, 0.5 * OUTER_M[2]], R_KB)
"""The basket's frame (the centre of its outer box) in ``K``."""


OPEN_FROM_RAD = 0.5
"""A door turned this far from shut (rad) counts as open: the hand reaches past it."""

PDDL = """\
(define (domain cabinet)
  (:requirements :strips :typing)
  (:types door cabinet thing target)
  (:predicates (handempty) (holding ?o - thing) (closed ?d - door) (opened ?c - cabinet) (door-of ?d - door ?c - cabinet)
               (in ?o - thing ?c - cabinet) (ontable ?o - thing) (fetch ?o - thing ?t - target) (fetch-any ?o - thing)
               (can-open ?d - door ?c - cabinet) (can-pick ?o - thing) (can-place ?o - thing ?t - target))
  (:action open
    :parameters (?d - door ?c - cabinet)
    :precondition (and (handempty) (closed ?d) (door-of ?d ?c) (can-open ?d ?c))
    :effect (and (opened ?c) (not (closed ?d))))
  (:action pick
    :parameters (?o - thing ?c - cabinet)
    :precondition (and (handempty) (in ?o ?c) (opened ?c) (can-pick ?o))
    :effect (and (holding ?o) (not (handempty)) (not (in ?o ?c))))
  (:action place
    :parameters (?o - thing ?t - target)
    :precondition (and (holding ?o) (can-place ?o ?t))
    :effect (and (fetch ?o ?t) (fetch-any ?o) (handempty) (not (holding ?o)))))
"""
"""The symbolic cabinet (:class:`caster_core.planning.SymbolicDomain`): open the closed door
with the hand empty, take a thing out of an opened cabinet, put the held thing in the target.
``pick ?o ?c`` runs ``pick[?o]``: the cabinet is context."""


def cabinet_frame(scene: SceneSpec) -> F:
    """``X_WK`` ``(4, 4)`` of the scene's cabinet (module docstring)."""
    return pose_to_matrix(np.asarray(scene.object("cabinet").pose, float)) @ np.linalg.inv(X_KB)


@dataclass(frozen=True)
class Fetch:
    """``fetch(thing, target)``: the thing ends upright in the target."""

    thing: str
    target: str

    def __str__(self) -> str:
        return f"fetch({self.thing}, {self.target})"


@dataclass(frozen=True)
class Goal:
    """One or more fetches joined by ``&`` (the grammar of :func:`caster_core.planning.parse_goal`
    with the verb ``fetch`` and a target given), in the order written."""

    fetches: tuple[Fetch, ...]

    def __str__(self) -> str:
        return " & ".join(str(f) for f in self.fetches)

    @classmethod
    def parse(cls, text: str) -> Goal:
        hint = "e.g. fetch(block, tray), or several joined by &: fetch(block, tray) & fetch(can, tray)"
        try:
            atoms = parse_goal(text)
        except BadInputError as exc:
            raise BadInputError(f"cabinet: {exc}", hint) from None
        for atom in atoms:
            if atom.verb != "fetch" or atom.target is None:
                raise BadInputError(f"cabinet: goal {text!r}: {str(atom)!r} is not fetch(THING, TARGET)", hint)
        return cls(tuple(Fetch(a.object, a.target) for a in atoms if a.target is not None))


@dataclass(frozen=True)
class Layout:
    """The numbers of a layout (what :func:`build_scene` builds): the cabinet's footprint centre
    ``xy`` (m, W) and ``yaw`` (rad), ``hinge_side`` (+1: the door hinged on its ``K`` +y
    edge, the robot's left at yaw 0; -1: on its -y edge), the ``things`` as ``(name, x, y, yaw)`` (their centres on
    the cabinet's floor in ``K``, m, and their turn about z, rad), the ``tray`` and the
    ``obstacle`` (or None) as ``(x, y, yaw)`` in ``W``, and the table."""

    xy: tuple[float, float]
    yaw: float
    hinge_side: float
    things: tuple[tuple[str, float, float, float], ...]
    tray: tuple[float, float, float]
    obstacle: tuple[float, float, float] | None
    table: TableSpec

    def thing_names(self) -> tuple[str, ...]:
        return tuple(t[0] for t in self.things)


class CabinetDomain:
    """Layouts, goals and the scripted teleoperator of the cabinet (module docstring)."""

    name = "cabinet"

    def __init__(self, config: EmptyConfig | None = None) -> None:
        self.config = config or EmptyConfig()

    def variants(self) -> tuple[str, ...]:
        return VARIANTS

    # --- layouts -----------------------------------------------------------------------------

    def layout(self, seed: int, variant: str = "sc") -> Layout:
        """The numbers of layout ``seed`` in ``variant`` (same arguments, same layout)."""
        check_variant(self.name, variant, VARIANTS)
        rng = np.random.default_rng([int(seed), VARIANTS.index(variant), 20261222])
        depth, width, _ = OUTER_M
        if variant == "gc":
            # At the table's side, turned towards the robot; the door hinged on the outer side
            # (it opens towards the table's edge), the tray towards the table's middle.
            side = float(rng.choice([-1.0, 1.0]))
            x, y = float(rng.uniform(0.74, 0.78)), side * float(rng.uniform(0.22, 0.27))
            yaw = math.atan2(y, x) + side * float(rng.uniform(-0.05, 0.1))
            hinge = side
        else:
            x, y = float(rng.uniform(0.76, 0.80)), float(rng.uniform(-0.08, 0.08))
            hinge = float(rng.choice([-1.0, 1.0]))
            # Turned a little, towards the hinge's side: the opening door swings clear of the robot's base.
            yaw = -hinge * float(rng.uniform(0.0, 0.18))
        front = -0.5 * depth
        if variant == "lh":
            row = front + float(rng.uniform(0.05, 0.06))
            things = [("block", row, 0.055 + float(rng.uniform(-0.005, 0.005)), float(rng.uniform(-0.2, 0.2))),
                      ("can", row, -0.055 + float(rng.uniform(-0.005, 0.005)), 0.0)]
            if int(rng.integers(2, 4)) == 3:
                things.append(("block_2", front + float(rng.uniform(0.125, 0.135)), float(rng.uniform(-0.03, 0.03)),
                               float(rng.uniform(-0.2, 0.2))))
        else:
            things = [("block", front + float(rng.uniform(0.05, 0.09)), float(rng.uniform(-0.04, 0.04)), float(rng.uniform(-0.25, 0.25)))]
        X_WK = _frame([x, y, 0.0], _yaw_matrix(yaw))

        def in_W(x_K: float, y_K: float, turn: float) -> tuple[float, float, float]:
            p = X_WK @ np.array([x_K, y_K, 0.0, 1.0])
            return (float(p[0]), float(p[1]), float(yaw + turn))

        # The tray beside the cabinet's front corner, away from the hinge: out of the door's
        # swing. With three places in it, its far end stays in front of the cabinet.
        tray = in_W(front - float(rng.uniform(*((0.12, 0.17) if variant == "lh" else (0.06, 0.14)))),
                    -hinge * (0.5 * width + float(rng.uniform(0.09, 0.12))), float(rng.uniform(-0.2, 0.2)))
        obstacle = None
        if variant == "gc":  # beside the hinge's side wall, just beyond where the opened door stands
            obstacle = in_W(front - float(rng.uniform(0.04, 0.12)), hinge * (0.5 * width + float(rng.uniform(0.09, 0.12))),
                            float(rng.uniform(-0.3, 0.3)))
        return Layout(xy=(x, y), yaw=float(yaw), hinge_side=hinge, things=tuple(things), tray=tray, obstacle=obstacle,
                      table=TableSpec(size=(1.8, 1.8), center=(0.5, 0.0), height=0.0, friction=1.0))

    def scene(self, seed: int, variant: str = "sc") -> SceneSpec:
        """The layout of ``seed`` in ``variant`` (same arguments, same scene)."""
        return build_scene(self.layout(seed, variant))

    def goals(self, seed: int, variant: str = "sc") -> tuple[str, ...]:
        """Every thing to the tray, and (with several things) all of them in turn."""
        things = self.layout(seed, variant).thing_names()
        goals = [str(Goal((Fetch(t, "tray"),))) for t in things]
        if len(things) > 1:
            goals.append(str(Goal(tuple(Fetch(t, "tray") for t in things))))
        return tuple(goals)

    def demonstration_goal(self, seed: int, variant: str | None = None) -> str:
        """The goal the demonstration of ``seed`` shows: every thing of the layout to the tray,
        in the layout's order (front ones first); in ``sc`` and ``gc`` (the default) that is
        ``fetch(block, tray)``."""
        things = self.layout(seed, variant or VARIANTS[0]).thing_names()
        return str(Goal(tuple(Fetch(t, "tray") for t in things)))

    def task(self, seed: int, variant: str, goal: str) -> TaskSpec:
        """Layout ``seed`` of ``variant`` with the success predicate of ``goal``: each fetched
        thing ``inside`` the tray (its centre within the rim, at most 6 cm above it) and
        ``upright`` (20 deg), and ``max_force`` of 20 N on the things left inside and the
        obstacle. Clock: 24 fps, ``SCRIPT_OPEN_S + SCRIPT_FETCH_S`` per thing of horizon and
        2 s more for things to settle."""
        parsed = Goal.parse(goal)
        scene = self.scene(seed, variant)
        names = scene.object_names()
        things = [n for n in names if n in THINGS]
        for fetch in parsed.fetches:
            if fetch.thing not in things:
                raise BadInputError(f"cabinet: goal {goal}: no thing '{fetch.thing}' in layout {seed} ({variant})",
                                    f"things: {', '.join(things)}")
            if fetch.target not in TARGETS:
                raise BadInputError(f"cabinet: goal {goal}: '{fetch.target}' is not a target", f"targets: {', '.join(TARGETS)}")
        moved = [f.thing for f in parsed.fetches]
        others = [t for t in things if t not in moved] + (["obstacle"] if "obstacle" in names else [])
        descriptions = {name: text for name, text in DESCRIPTIONS.items() if name in names}
        success: list[dict[str, object]] = []
        for fetch in parsed.fetches:
            success.append({"type": "inside", "object": fetch.thing, "container": fetch.target, "above_rim_m": 0.06,
                            "tolerance_m": 0.005})
            success.append({"type": "upright", "object": fetch.thing, "max_tilt_deg": 20.0})
        if others:
            success.append({"type": "max_force", "objects": others, "limit_n": 20.0})
        prompt = ", then ".join(f"take {descriptions[f.thing]} out of the cabinet and put it in {descriptions[f.target]}"
                                for f in parsed.fetches)
        horizon_s = SCRIPT_OPEN_S + SCRIPT_FETCH_S * len(moved)
        return TaskSpec.model_validate({
            "name": f"cabinet_{variant}_{seed}", "prompt": prompt, "scene": scene, "targets": moved,
            "context": sorted({f.target for f in parsed.fetches}) + ["door", "cabinet"], "irrelevant": others,
            "descriptions": descriptions, "success": {"type": "all", "of": success},
            "constraints": ConstraintsSpec(max_force_n=20.0, joint_limits=True),
            "clock": ClockSpec(num_frames=int(round((horizon_s + 2.0) * 24.0)) + 1, fps=24.0), "horizon_s": horizon_s,
        })

    # --- the scripted teleoperator --------------------------------------------------------------

    def symbols(self, task: TaskSpec, poses_W: Mapping[str, F]) -> SymbolicDomain:
        """The hand-written symbolic cabinet (:data:`PDDL`) with the facts of the twin's state
        ``poses_W`` (entity -> ``X_WO`` ``(4, 4)``): ``closed`` while the door is turned less
        than ``OPEN_FROM_RAD`` from shut, else ``opened``; ``in THING cabinet`` for a thing whose
        origin lies inside the cabinet's outer box, ``ontable`` for one outside it on the table;
        ``handempty`` (the arm starts open)."""
        X_WK = cabinet_frame(task.scene)
        R_KD = X_WK[:3, :3].T @ np.asarray(poses_W["door"], float)[:3, :3]
        door_rad = float(np.arccos(np.clip(0.5 * (np.trace(R_KD) - 1.0), -1.0, 1.0)))
        facts = ["(handempty)", "(door-of door cabinet)", "(closed door)" if door_rad < OPEN_FROM_RAD else "(opened cabinet)"]
        things = [o.name for o in task.scene.objects if o.name in THINGS]
        half = 0.5 * np.asarray(OUTER_M[:2])
        for name in things:
            p_K = np.linalg.inv(X_WK) @ np.append(np.asarray(poses_W[name], float)[:3, 3], 1.0)
            inside = bool(np.all(np.abs(p_K[:2]) <= half) and 0.0 <= p_K[2] <= OUTER_M[2])
            facts.append(f"(in {name} cabinet)" if inside else f"(ontable {name})")
        objects = {"door": "door", "cabinet": "cabinet"} | {t: "thing" for t in things} | {t: "target" for t in TARGETS}
        return SymbolicDomain(PDDL, objects, tuple(facts))

    def script(self, task: TaskSpec, goal: str) -> tuple[F, F, tuple[SkillSegment, ...]]:
        kinematics = RobotKinematics.load(task.scene.robot.name)
        script, segments = fetch_script(task, Goal.parse(goal), home_tcp(task, kinematics)[:3].copy())
        q, gripper = script_trajectory(task, script, kinematics)
        return q, gripper, segments


def build_scene(layout: Layout) -> SceneSpec:
    """The scene of ``layout``: the cabinet with its door and handle, the things, the tray, an
    obstacle, two cameras."""
    X_WK = _frame([layout.xy[0], layout.xy[1], 0.0], _yaw_matrix(layout.yaw))
    depth, width, height = OUTER_M
    s = layout.hinge_side
    X_WB = X_WK @ X_KB
    white, wood = (0.88, 0.88, 0.85, 1.0), (0.62, 0.45, 0.3, 1.0)
    objects = [ObjectSpec(name="cabinet", shape=BasketShape(type="basket", inner_size=INNER_M, wall_thickness=WALL_M),
                          pose=_pose7(X_WB), mass_kg=5.0, rgba=white, fixed=True)]
    door_x = -0.5 * depth - DOOR_GAP_M - 0.5 * DOOR_THICKNESS_M
    door_h = height - DOOR_LIFT_M  # clear of the table: it swings free
    X_WD = X_WK @ _frame([door_x, 0.0, height - 0.5 * door_h], np.eye(3))
    # The hinge: the door's outer edge on the hinge side; opening turns the free edge towards the robot.
    anchor_K = np.array([-0.5 * depth - DOOR_GAP_M - DOOR_THICKNESS_M, s * 0.5 * width, 0.5 * height, 1.0])
    X_BK = np.linalg.inv(X_KB)
    hinge = HingeSpec(parent="cabinet", axis=tuple(float(v) for v in X_BK[:3, :3] @ np.array([0.0, 0.0, -s])),
                      anchor=tuple(float(v) for v in (X_BK @ anchor_K)[:3]), range_rad=DOOR_RANGE_RAD, initial_rad=0.0,
                      damping=DOOR_DAMPING)
    objects.append(ObjectSpec(name="door", shape=BoxShape(type="box", size=(DOOR_THICKNESS_M, width, door_h)), pose=_pose7(X_WD),
                              mass_kg=0.6, friction=1.0, rgba=wood, attached=hinge))
    # The handle on the door's outside near its free edge, its top level with the door's; its
    # hinge (an anchor on the door's outer face, in the door's frame) barely turns.
    normal, _, tall = HANDLE_SIZE_M
    handle_K = [door_x - 0.5 * DOOR_THICKNESS_M - 0.5 * normal, -s * (0.5 * width - HANDLE_FROM_EDGE_M), height - 0.5 * tall]
    stiff = HingeSpec(parent="door", axis=(0.0, 0.0, 1.0), anchor=(-0.5 * DOOR_THICKNESS_M, float(handle_K[1]), 0.0),
                      range_rad=(-0.005, 0.005), initial_rad=0.0, damping=0.5)
    objects.append(ObjectSpec(name="handle", shape=BoxShape(type="box", size=HANDLE_SIZE_M), pose=_pose7(X_WK @ _frame(handle_K, np.eye(3))),
                              mass_kg=0.03, friction=1.0, rgba=(0.1, 0.1, 0.1, 1.0), attached=stiff))
    for name, x, y, yaw in layout.things:
        shape, mass, rgba = THINGS[name]
        X = X_WK @ _frame([x, y, WALL_M + 0.5 * _height(shape)], _yaw_matrix(yaw))
        objects.append(ObjectSpec(name=name, shape=shape, pose=_pose7(X), mass_kg=mass, friction=1.0, rgba=rgba))
    tx, ty, tyaw = layout.tray
    objects.append(ObjectSpec(name="tray", shape=TRAY, pose=_pose7(_frame([tx, ty, 0.5 * TRAY.height], _yaw_matrix(tyaw))),
                              mass_kg=0.3, friction=1.0, rgba=(0.55, 0.57, 0.6, 1.0)))
    if layout.obstacle is not None:
        ox, oy, oyaw = layout.obstacle
        objects.append(ObjectSpec(name="obstacle", shape=BoxShape(type="box", size=(0.07, 0.07, 0.22)),
                                  pose=_pose7(_frame([ox, oy, 0.11], _yaw_matrix(oyaw))), mass_kg=0.8, rgba=(0.3, 0.6, 0.35, 1.0)))
    cameras = (
        CameraSpec(name="front", width=320, height=240, fovy_deg=50.0, position=(0.02, -0.56, 0.5), look_at=(0.68, 0.0, 0.08)),
        CameraSpec(name="side", width=320, height=240, fovy_deg=50.0, position=(0.02, 0.56, 0.5), look_at=(0.68, 0.0, 0.08)),
    )
    return SceneSpec(table=layout.table, objects=tuple(objects), cameras=cameras)


# --- the scripted teleoperator ----------------------------------------------------------------------

SCRIPT_OPEN_S = 11.0
"""Time budgeted for opening the door and turning the hand level (s); the horizon is this plus
``SCRIPT_FETCH_S`` per thing."""
SCRIPT_FETCH_S = 8.5
"""Time budgeted for fetching one thing (s)."""
OPEN_TO_RAD = 1.66
"""How far the script pulls the door open (rad)."""
HANDLE_GRASP_BELOW_TOP_M = 0.022
"""The TCP's depth below the handle's top in its grasp (m)."""
GRASP_BELOW_TOP_M = 0.022
"""The TCP's depth below a thing's top in its front grasp (m)."""
REACH_FROM_M = 0.11
"""How far in front of the opening the hand lines up with a thing before reaching in (m)."""
LIFT_M = 0.015
"""How far a grasped thing is lifted off the cabinet's floor before it is carried out (m)."""
OVER_DOOR_M = 0.09
"""How far above the cabinet's top the TCP passes from the handle to the opening (m)."""
TURN_ABOVE_M = 0.06
"""How far above a thing's grasp height the wrist's turn into the level grasp ends (m)."""
LEVEL_SEED_Q = (0.7, 0.86, -0.6, -2.2, -2.7, 1.9, 1.2)
"""Where the IK of the level grasp starts (rad; joint 1 added to the target's bearing): the
wrist turned over (joint 5 near its limit), which lets the Panda hold its hand level low over
the table, and the elbow to the left of the line from the base to the hand. For a door hinged
on the left the script mirrors it (joints 1, 3 and 5 negated, joint 7 0.4 rad): the forearm
stays on the side away from the open door."""


@dataclass
class ArcScript(SlerpScript):
    """A :class:`~caster_tasks.references.SlerpScript` (the orientation along the shortest
    turn between waypoints) with arcs: :meth:`arc` turns the TCP about a vertical axis, its
    position along the circle and its orientation by the same angle about world z."""

    arcs: dict[int, tuple[F, float]] = field(default_factory=dict)

    def arc(self, name: str, pivot: F, angle_rad: float, duration_s: float) -> ArcScript:
        """Turn about the vertical line through ``pivot`` (m, W) by ``angle_rad`` (right-handed
        about world z), ``|angle_rad| < pi``."""
        position, rotvec = self._last()
        if not abs(angle_rad) < math.pi:
            raise ValueError(f"arc(): the turn must be under pi rad, got {angle_rad}")
        end = pivot + _yaw_matrix(angle_rad) @ (position - pivot)
        end[2] = position[2]
        turned = quat_multiply(quat_from_rotvec(np.array([0.0, 0.0, angle_rad])), quat_from_rotvec(rotvec))
        self.arcs[len(self.segments)] = (np.asarray(pivot, float), float(angle_rad))
        self.segments.append(Segment(name, end, rotvec_from_quat(turned), float(duration_s)))
        return self

    def sample(self, fps: float, num_frames: int) -> tuple[F, F, F]:
        """:meth:`SlerpScript.sample` with the positions of arc segments on their circles (the
        same cosine speed profile along the angle)."""
        positions, rotvecs, gripper = super().sample(fps, num_frames)
        times = np.arange(num_frames) / fps
        t0, p0 = 0.0, self.start
        for k, seg in enumerate(self.segments):
            t1 = t0 + seg.duration_s
            if k in self.arcs:
                pivot, angle = self.arcs[k]
                inside = (times >= t0) & ((times < t1) | (k == len(self.segments) - 1))
                s = np.clip((times[inside] - t0) / max(seg.duration_s, 1e-9), 0.0, 1.0)
                s = 0.5 * (1.0 - np.cos(np.pi * s))
                offset = p0 - pivot
                c, sn = np.cos(s * angle), np.sin(s * angle)
                positions[inside, 0] = pivot[0] + c * offset[0] - sn * offset[1]
                positions[inside, 1] = pivot[1] + sn * offset[0] + c * offset[1]
                positions[inside, 2] = p0[2] + (seg.position[2] - p0[2]) * s
            t0, p0 = t1, seg.position
        return positions, rotvecs, gripper


def _top_rotvec(yaw: float) -> F:
    """The world-frame turn of the home TCP orientation (pointing down, TCP x along world x)
    that turns TCP x to ``yaw``."""
    return np.array([0.0, 0.0, yaw])


def level_rotvec(yaw: float) -> F:
    """The world-frame turn of the home TCP orientation into a level front grasp: the TCP's z
    (the approach) horizontal at ``yaw``, its x down (the wrist above the hand), its y (the
    fingers' closing line) to the approach's left."""
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = np.array([0.0, 0.0, -1.0])
    axes = np.stack([x, np.cross(d, x), d], axis=1)
    return rotvec_from_quat(matrix_to_quat(axes @ HOME_TCP_AXES.T))


def _height(shape: BoxShape | CylinderShape) -> float:
    return float(shape.size[2]) if isinstance(shape, BoxShape) else float(shape.height)


def fetch_script(task: TaskSpec, goal: Goal, start: F, open_door: bool = True) -> tuple[Script, tuple[SkillSegment, ...]]:
    """The TCP script that opens the door and fetches ``goal``'s things into the tray in turn,
    and its skills: ``open[door,cabinet]`` (until the gripper command has let go of the
    handle), then per thing ``pick[THING]`` (until the command has closed on it) and
    ``place[THING,tray]`` (until it has let go; the last to the end). ``open_door=False``
    skips the opening (the door stays shut: the hand meets it).

    Path (module docstring): above the handle, down, close, along the door's arc to
    ``OPEN_TO_RAD``, open, up ``OVER_DOOR_M`` above the cabinet; over the door's top edge to
    above the middle of the opening, ``REACH_FROM_M`` in front of it; down to ``TURN_ABOVE_M``
    above the first grasp height, turning the hand level in joint space; per thing: down to
    the thing's grasp height in front of it, in, close, up ``LIFT_M``, out, to
    ``SPOT_APPROACH_M`` in front of its place in the tray, forwards, down, open, back, and,
    before the next thing, to in front of it again."""
    scene = task.scene
    poses = initial_poses(scene)
    X_WK = cabinet_frame(scene)
    yaw = math.atan2(X_WK[1, 0], X_WK[0, 0])
    R_WK = X_WK[:3, :3]
    depth, width, height = OUTER_M
    door, handle = scene.object("door"), scene.object("handle")
    assert door.attached is not None and isinstance(handle.shape, BoxShape)
    X_WB = poses["cabinet"]
    pivot = (X_WB @ np.array([*door.attached.anchor, 1.0]))[:3]
    axis_W = X_WB[:3, :3] @ door.attached.axis_unit()
    opening_sign = float(np.sign(axis_W[2]))  # +1: the door opens turning left (counter-clockwise seen from above)
    handle_top = poses["handle"][:3, 3] + [0.0, 0.0, 0.5 * handle.shape.size[2]]
    handle_grasp = handle_top - [0.0, 0.0, HANDLE_GRASP_BELOW_TOP_M]

    def in_K(x: float, y: float, z: float) -> F:
        return (X_WK @ np.array([x, y, z, 1.0]))[:3]

    script = ArcScript(start)
    segments: list[SkillSegment] = []
    fps, horizon = task.clock.fps, task.clock.num_frames

    def frame_at(t: float) -> int:
        return min(horizon - 1, int(math.ceil(t * fps)))

    mark = 0
    over_z = height + OVER_DOOR_M
    if open_door:
        # The fingers close across the handle (along the door); the hand's yaw turns by the
        # door's angle while pulling. Its start (TCP x into the cabinet for a door opening
        # counter-clockwise, out of it otherwise) keeps the wrist's last joint within range.
        turn = opening_sign * OPEN_TO_RAD
        grip_yaw = yaw if turn > 0 else yaw + math.pi
        above = handle_grasp + [0.0, 0.0, 0.08]
        # Half way there first, so that the hand turns the way that keeps the wrist in range.
        script.move("towards_handle", 0.5 * (start + above), 0.8, rotvec=_top_rotvec(0.5 * grip_yaw))
        script.move("to_handle", above, 0.8, rotvec=_top_rotvec(grip_yaw))
        script.move("onto_handle", handle_grasp, 0.7).close(0.5)
        script.arc("pull", pivot, turn, 3.2).open(0.4)
        end = frame_at(script.grasps[-1][1] + GRIPPER_RAMP_S)
        segments.append(SkillSegment("open", mark, end, ("door", "cabinet"), "cabinet"))
        mark = end
        last = script.segments[-1].position
        script.move("up", [last[0], last[1], over_z], 0.8)
    level = level_rotvec(yaw)
    X_WT = poses["tray"]
    tray_floor = float(X_WT[2, 3]) - 0.5 * TRAY.height + TRAY.thickness
    spots = [k - 0.5 * (len(goal.fetches) - 1) for k in range(len(goal.fetches))][::-1]  # far end of the tray first
    for k, fetch in enumerate(goal.fetches):
        thing = scene.object(fetch.thing)
        h = _height(thing.shape)
        X_WO = poses[fetch.thing]
        centre_K = np.linalg.inv(X_WK) @ np.array([*X_WO[:3, 3], 1.0])
        grasp_z = WALL_M + h - GRASP_BELOW_TOP_M
        grasp = in_K(centre_K[0], centre_K[1], grasp_z)
        before = in_K(-0.5 * depth - REACH_FROM_M, centre_K[1], grasp_z)
        if k == 0:
            # Over the door's top edge to above the place in front of the opening, still a top
            # grasp; there the wrist turns over into the level grasp (in joint space, in the
            # clear space in front of the cabinet) and the hand comes down in front of the opening.
            # The turn happens in front of the middle of the opening, as far from the open door
            # as it gets (the hand sweeps sideways while the wrist turns over).
            middle = in_K(-0.5 * depth - REACH_FROM_M, 0.0, grasp_z + TURN_ABOVE_M)
            script.move("across", [middle[0], middle[1], over_z], 1.2)
            seed = np.array(LEVEL_SEED_Q)
            if opening_sign < 0:  # the door opens to the left: the elbow to the right
                seed[[0, 2, 4]] *= -1.0
                seed[6] = 0.4
            seed[0] += math.atan2(middle[1], middle[0])
            script.joint_move("turn", middle, 2.4, level, seed)
        else:
            script.move("to_opening", before + [0.0, 0.0, LIFT_M], 1.2)
        script.move("down", before, 0.7).move("reach", grasp, 1.0).close(0.5)
        end = frame_at(script.grasps[-1][0] + GRIPPER_RAMP_S)
        segments.append(SkillSegment("pick", mark, end, (fetch.thing,), fetch.thing))
        mark = end
        script.move("lift", grasp + [0.0, 0.0, LIFT_M], 0.5).move("out", before + [0.0, 0.0, LIFT_M], 1.0)
        spot = (X_WT @ np.array([spots[k] * SPOT_SPACING_M, 0.0, 0.0, 1.0]))[:3]
        release = np.array([spot[0], spot[1], tray_floor + h - GRASP_BELOW_TOP_M + 0.004])
        # To in front of the place first, then forwards to it: the fingers never sweep over
        # things already in the tray (they stand further on).
        script.move("carry", release + [0.0, 0.0, 0.03] - SPOT_APPROACH_M * R_WK[:, 0], 1.2)
        script.move("forward", release + [0.0, 0.0, 0.03], 0.5).move("lower", release, 0.5).open(0.4)
        back = release - 0.09 * R_WK[:, 0]
        script.move("back", back, 0.7)
        last_fetch = k == len(goal.fetches) - 1
        end = horizon if last_fetch else frame_at(script.grasps[-1][1] + GRIPPER_RAMP_S)
        segments.append(SkillSegment("place", mark, end, (fetch.thing, fetch.target), fetch.target))
        mark = end
        if last_fetch:
            script.move("retreat", back + [0.0, 0.0, 0.05], 0.5)
    return script, tuple(segments)
