"""The ``mug_tree`` domain: mugs of two heights and a tree with pegs, within the Panda's reach.

Geometry. The tree is a trunk (a fixed cylinder on a fixed round base) with four pegs, fixed
capsules sticking out of the trunk and tilted up by ``PEG_TILT_RAD``: two low ones
(``peg_low_1``, ``peg_low_2``) and two high ones (``peg_high_1``, ``peg_high_2``), all facing
the robot's side of the tree. A mug (a bucket with a handle) hangs by its handle; a hung mug
swings until its centre of mass is under the peg, and a tall mug on a low peg then reaches the
table: only the short mug fits the low pegs. That is a fact of the scene (measured by
``benchmarks`` / the tests in the twin), not a rule in the code: :meth:`MugTreeDomain.goals`
offers every mug on every peg, and the twin decides.

Frames. A peg's frame ``P`` has its z along the peg, pointing out of the trunk, and its x the
component of world up orthogonal to it; a mug's frame ``O`` has z along its axis (up when it
stands) and its handle along +x.

Variants (:data:`VARIANTS`): ``sc`` new configurations (the tree and the mugs moved and turned),
``gc`` geometric constraints (``sc`` plus a box next to the tree and the tree at the table's
side edge), ``lh`` long horizon (``sc`` with four mugs, two of each height; the second of each
height pink or green, :data:`MUG_COLOURS`).

Goals: ``hang(MUG, PEG)``, several joined by ``&`` as :mod:`caster_core.planning` writes goals,
``?`` for any peg (``hang(mug_short, peg_low_1) & hang(mug_tall, ?)``); each mug ``hung`` (for
``?``: on any peg), ``max_force`` on the mugs the goal does not name and the obstacle.
:meth:`MugTreeDomain.trial_goal` is every mug of a layout on any peg.

The scripted teleoperator hangs one mug per pick: top grasp across the mug's body (the
fingers' closing line turned 45 deg from the mug's y, the same for every peg), lift, carry
round the front of the tree to where the handle's opening lines up with the peg beyond its
tip, slide the handle onto the peg along the peg's axis, lower until the handle's top bar
rests on the peg, open, and back out (:func:`_hang_moves`). A goal of several mugs (every peg
named) hangs them in the order written, each from where the previous one ended
(:func:`hang_script`), with three changes that keep the hand off what is hung or still standing:
over the tree to the next mug (``TRANSIT_Z``), down to a low peg above the place in front of
its tip clear of the mugs on the table (``OUTSIDE_M``), and, with both low pegs in the goal, each
mug's body on the side away from the other low peg. A single ``hang`` keeps the path its
recorded demonstrations have.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import SkillSegment
from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_quat, quat_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.planning import ANY, SymbolicDomain, parse_goal
from caster_core.predicates import HungPredicate, evaluate
from caster_core.scene import (
    BoxShape,
    BucketShape,
    CameraSpec,
    CapsuleShape,
    CylinderShape,
    HandleSpec,
    ObjectSpec,
    SceneSpec,
    TableSpec,
)
from caster_core.specs import ClockSpec, ConstraintsSpec, EmptyConfig, TaskSpec
from caster_tasks.domains import check_variant
from caster_tasks.references import GRIPPER_RAMP_S, Script, home_tcp, script_trajectory

F = NDArray[np.float64]

VARIANTS = ("sc", "gc", "lh")

TRUNK_RADIUS = 0.015
PEG_RADIUS = 0.005
PEG_LENGTH = 0.11
PEG_TILT_RAD = math.radians(12.0)
PEGS = {  # name -> (height of the peg's root on the trunk (m), azimuth from the robot-facing direction (rad))
    "peg_low_1": (0.09, math.radians(-25.0)),
    "peg_low_2": (0.09, math.radians(25.0)),
    "peg_high_1": (0.30, math.radians(-90.0)),
    "peg_high_2": (0.30, math.radians(90.0)),
}
TRUNK_HEIGHT = 0.33

MUGS = {  # kind -> (height, top radius, bottom radius, handle height, handle centre z, rgba)
    "mug_short": (0.075, 0.030, 0.027, 0.052, 0.004, (0.85, 0.25, 0.2, 1.0)),
    "mug_tall": (0.115, 0.030, 0.028, 0.060, 0.017, (0.2, 0.45, 0.85, 1.0)),
}
MUG_COLOURS = {  # mug -> (colour word, rgba): the first mug of each height has its kind's colour
    "mug_short": ("red", MUGS["mug_short"][5]),
    "mug_tall": ("blue", MUGS["mug_tall"][5]),
    "mug_short_2": ("pink", (0.94, 0.59, 0.71, 1.0)),
    "mug_tall_2": ("green", (0.2, 0.67, 0.24, 1.0)),
}
"""The colours of the mugs: in ``lh`` the second mug of each height (the same shape and mass as
the first) has its own colour, so that a colour segmenter tells the look-alikes apart (words of
:mod:`caster_vision.segmentation.colours`: not the obstacle's green nor the pegs' gold)."""
HANDLE_REACH = 0.032
HANDLE_THICKNESS = 0.007
HANDLE_WIDTH = 0.012


PDDL = """\
(define (domain mug_tree)
  (:requirements :strips :typing)
  (:types mug peg)
  (:predicates (handempty) (holding ?m - mug) (ontable ?m - mug) (free ?p - peg)
               (hang ?m - mug ?p - peg) (hang-any ?m - mug)
               (can-pick ?m - mug) (can-place ?m - mug ?p - peg))
  (:action pick
    :parameters (?m - mug)
    :precondition (and (handempty) (ontable ?m) (can-pick ?m))
    :effect (and (holding ?m) (not (handempty)) (not (ontable ?m))))
  (:action place
    :parameters (?m - mug ?p - peg)
    :precondition (and (holding ?m) (free ?p) (can-place ?m ?p))
    :effect (and (hang ?m ?p) (hang-any ?m) (handempty) (not (holding ?m)) (not (free ?p)))))
"""
"""The symbolic mug tree (:class:`caster_core.planning.SymbolicDomain`): pick a mug off the
table with the hand empty, hang the held mug on a free peg."""


@dataclass(frozen=True)
class Hang:
    """``hang(mug, peg)``; ``peg`` is None for ``hang(mug, ?)`` (any peg)."""

    mug: str
    peg: str | None

    def __str__(self) -> str:
        return f"hang({self.mug}, {self.peg or ANY})"


@dataclass(frozen=True)
class Goal:
    """One or more hangs joined by ``&`` (the grammar of :func:`caster_core.planning.parse_goal`
    with the verb ``hang``; ``?`` leaves the peg open), in the order written."""

    hangs: tuple[Hang, ...]

    def __str__(self) -> str:
        return " & ".join(str(h) for h in self.hangs)

    @classmethod
    def parse(cls, text: str) -> Goal:
        hint = "e.g. hang(mug_short, peg_low_1), or several joined by &: hang(mug_short, peg_low_1) & hang(mug_tall, ?)"
        try:
            atoms = parse_goal(text)
        except BadInputError as exc:
            raise BadInputError(f"mug_tree: goal {text!r} is not hang(MUG, PEG) or several joined by & ({exc.args[0]})", hint) from None
        for atom in atoms:
            if atom.verb != "hang":
                raise BadInputError(f"mug_tree: goal {text!r}: {str(atom)!r} is not hang(MUG, PEG)", hint)
        return cls(tuple(Hang(a.object, a.target) for a in atoms))


def mug_shape(kind: str) -> BucketShape:
    height, r_top, r_bottom, handle_h, handle_z, _ = MUGS[kind]
    return BucketShape(type="bucket", radius_top=r_top, radius_bottom=r_bottom, height=height, thickness=0.004, segments=20,
                       handle=HandleSpec(height=handle_h, reach=HANDLE_REACH, thickness=HANDLE_THICKNESS, width=HANDLE_WIDTH, center_z=handle_z))


def mug_names(variant: str) -> tuple[str, ...]:
    """The mugs of ``variant``'s layouts, in the scene's order."""
    return ("mug_short", "mug_tall") + (("mug_short_2", "mug_tall_2") if variant == "lh" else ())


def mug_kind(name: str) -> str:
    """``mug_short_2`` -> ``mug_short``."""
    return re.sub(r"_\d+$", "", name)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


def peg_frame(tree_xy: F, tree_yaw: float, height: float, azimuth: float) -> F:
    """``X_WP`` ``(4, 4)`` of a peg's centre frame (z along the peg, outwards; x the up
    component orthogonal to it)."""
    facing = tree_yaw + math.pi + azimuth  # the tree's front faces the robot (-x) at yaw 0
    out = np.array([math.cos(facing) * math.cos(PEG_TILT_RAD), math.sin(facing) * math.cos(PEG_TILT_RAD), math.sin(PEG_TILT_RAD)])
    up = np.array([0.0, 0.0, 1.0]) - math.sin(PEG_TILT_RAD) * out
    up /= np.linalg.norm(up)
    root = np.array([tree_xy[0], tree_xy[1], height]) + TRUNK_RADIUS * 0.7 * np.array([math.cos(facing), math.sin(facing), 0.0])
    X = np.eye(4)
    X[:3, :3] = np.stack([up, np.cross(out, up), out], axis=1)
    X[:3, 3] = root + 0.5 * PEG_LENGTH * out
    return X


def _pose7(X: F) -> tuple[float, ...]:
    return (*(float(v) for v in X[:3, 3]), *(float(v) for v in matrix_to_quat(X[:3, :3])))


def _mug_spots(rng: np.random.Generator, count: int, taken: list[tuple[F, float]], side: float) -> list[F] | None:
    """``count`` mug positions on the table's ``side`` (the sign of y) half, ``MUG_SPACING_M``
    apart and clear of ``taken`` (centre, clearance) places; whole sets are drawn again when one
    does not fit (None after 50 tries)."""
    for _ in range(50):
        spots: list[F] = []
        for _ in range(200):
            xy = np.array([rng.uniform(0.28, 0.62), side * rng.uniform(0.0, 0.36)])
            if (all(np.linalg.norm(xy - other) > clearance + 0.075 for other, clearance in taken)
                    and all(np.linalg.norm(xy - other) > MUG_SPACING_M for other in spots)):
                spots.append(xy)
                if len(spots) == count:
                    return spots
    return None


class MugTreeDomain:
    """Layouts, goals and the scripted teleoperator of the mug tree (module docstring)."""

    name = "mug_tree"

    def __init__(self, config: EmptyConfig | None = None) -> None:
        self.config = config or EmptyConfig()

    def variants(self) -> tuple[str, ...]:
        return VARIANTS

    # --- layouts -----------------------------------------------------------------------------

    def scene(self, seed: int, variant: str = "sc") -> SceneSpec:
        """The layout of ``seed`` in ``variant`` (same arguments, same scene)."""
        check_variant(self.name, variant, VARIANTS)
        rng = np.random.default_rng([int(seed), VARIANTS.index(variant), 20261221])
        # A large top, so that the cameras see table and not the floor beyond it.
        table = TableSpec(size=(1.8, 1.8), center=(0.5, 0.0), height=0.0, friction=1.0)
        if variant == "gc":
            side = rng.choice([-1.0, 1.0])
            tree_xy = np.array([rng.uniform(0.50, 0.58), side * rng.uniform(0.30, 0.32)])
        else:
            tree_xy = np.array([rng.uniform(0.50, 0.60), rng.uniform(0.06, 0.20)])
        tree_yaw = float(rng.uniform(-math.radians(20.0), math.radians(20.0)))
        trunk_rgba, base_rgba, peg_rgba = (0.12, 0.12, 0.13, 1.0), (0.5, 0.5, 0.53, 1.0), (0.86, 0.7, 0.24, 1.0)
        objects = [
            ObjectSpec(name="tree_base", shape=CylinderShape(type="cylinder", radius=0.06, height=0.016),
                       pose=(float(tree_xy[0]), float(tree_xy[1]), 0.008, 1.0, 0.0, 0.0, 0.0), mass_kg=1.0, rgba=base_rgba, fixed=True),
            ObjectSpec(name="tree", shape=CylinderShape(type="cylinder", radius=TRUNK_RADIUS, height=TRUNK_HEIGHT - 0.016),
                       pose=(float(tree_xy[0]), float(tree_xy[1]), 0.016 + 0.5 * (TRUNK_HEIGHT - 0.016), 1.0, 0.0, 0.0, 0.0),
                       mass_kg=1.0, rgba=trunk_rgba, fixed=True),
        ]
        for peg, (height, azimuth) in PEGS.items():
            objects.append(ObjectSpec(name=peg, shape=CapsuleShape(type="capsule", radius=PEG_RADIUS, length=PEG_LENGTH),
                                      pose=_pose7(peg_frame(tree_xy, tree_yaw, height, azimuth)), mass_kg=0.05,
                                      rgba=peg_rgba, fixed=True))
        mugs = list(mug_names(variant))
        placed: list[tuple[F, float]] = [(tree_xy, 0.175)]
        if variant == "gc":
            box_at = tree_xy + np.array([rng.uniform(-0.04, 0.04), -np.sign(tree_xy[1]) * 0.17])
            objects.append(ObjectSpec(name="obstacle", shape=BoxShape(type="box", size=(0.06, 0.06, 0.16)),
                                      pose=(float(box_at[0]), float(box_at[1]), 0.08, *_yaw_quat(float(rng.uniform(-0.5, 0.5)))),
                                      mass_kg=0.6, rgba=(0.3, 0.6, 0.35, 1.0)))
            placed.append((box_at, 0.09))
        spots = _mug_spots(rng, len(mugs), placed, -float(np.sign(tree_xy[1])))
        if spots is None:
            raise BadInputError(f"mug_tree: seed {seed} ({variant}): no free places for {len(mugs)} mugs", "try another seed")
        for name, xy in zip(mugs, spots):
            shape = mug_shape(mug_kind(name))
            yaw = float(rng.uniform(-math.radians(50.0), math.radians(50.0)))
            objects.append(ObjectSpec(name=name, shape=shape, pose=(float(xy[0]), float(xy[1]), 0.5 * shape.height, *_yaw_quat(yaw)),
                                      mass_kg=0.25, friction=1.0, rgba=MUG_COLOURS[name][1]))
        cameras = (
            CameraSpec(name="front", width=320, height=240, fovy_deg=45.0, position=(1.05, -0.05, 0.95), look_at=(0.45, 0.0, 0.06)),
            CameraSpec(name="side", width=320, height=240, fovy_deg=45.0, position=(0.45, -0.62, 1.0), look_at=(0.47, 0.02, 0.06)),
        )
        return SceneSpec(table=table, objects=tuple(objects), cameras=cameras)

    def goals(self, seed: int, variant: str = "sc") -> tuple[str, ...]:
        scene = self.scene(seed, variant)
        mugs = [o.name for o in scene.objects if o.name.startswith("mug")]
        return tuple(str(Goal((Hang(m, p),))) for m in mugs for p in PEGS)

    def demonstration_goal(self, seed: int, variant: str | None = None) -> str:
        """Seeds cycle over the pegs (seed mod 4), the short mug on a low peg and the tall mug
        on a high one: 20 seeds give 5 demonstrations per peg (the same in every variant: each
        has both mugs)."""
        peg = sorted(PEGS)[int(seed) % len(PEGS)]
        return str(Goal((Hang("mug_short" if "low" in peg else "mug_tall", peg),)))

    def trial_goal(self, seed: int, variant: str = "sc") -> str:
        """The bench goal of layout ``seed`` in ``variant``: every mug of the layout on a peg
        left to the planner, in the scene's order (``hang(mug_short, ?) & hang(mug_tall, ?)``;
        in ``lh`` the four mugs). The same for every seed of a variant."""
        check_variant(self.name, variant, VARIANTS)
        return str(Goal(tuple(Hang(m, None) for m in mug_names(variant))))

    def task(self, seed: int, variant: str, goal: str) -> TaskSpec:
        """Layout ``seed`` of ``variant`` with the success predicate of ``goal``: per atom
        ``hung(MUG, PEG)`` (for ``?``: ``any`` of ``hung`` on each peg), and ``max_force`` of
        20 N on the mugs the goal does not name and the obstacle. Clock: 24 fps,
        ``24 (12 n + 8) + 1`` frames for ``n`` atoms (``SCRIPT_HANG_S`` of horizon per hang,
        ``SETTLE_S`` more for the last hung mug to stop swinging)."""
        parsed = Goal.parse(goal)
        scene = self.scene(seed, variant)
        names = scene.object_names()
        mugs = [n for n in names if n.startswith("mug")]
        for hang in parsed.hangs:
            if hang.mug not in mugs:
                raise BadInputError(f"mug_tree: goal {goal}: no mug '{hang.mug}' in layout {seed} ({variant})",
                                    f"objects: {', '.join(names)}")
            if hang.peg is not None and hang.peg not in PEGS:
                raise BadInputError(f"mug_tree: goal {goal}: no peg '{hang.peg}' in layout {seed} ({variant})",
                                    f"objects: {', '.join(names)}")
        hung = [h.mug for h in parsed.hangs]
        n = len(parsed.hangs)
        others = tuple(n for n in mugs if n not in hung) + (("obstacle",) if "obstacle" in names else ())
        descriptions = {"tree": "the black trunk of the mug tree", "tree_base": "the grey round base of the mug tree",
                        "obstacle": "a green box"}
        for peg in PEGS:
            level, side = peg.split("_")[1:]
            descriptions[peg] = f"the {level} {'right' if side == '1' else 'left'} gold peg of the mug tree"
        for name in mugs:
            descriptions[name] = f"a {'short' if mug_kind(name) == 'mug_short' else 'tall'} {MUG_COLOURS[name][0]} mug"
        success: list[dict[str, object]] = []
        for hang in parsed.hangs:
            if hang.peg is not None:
                success.append({"type": "hung", "object": hang.mug, "peg": hang.peg})
            else:
                success.append({"type": "any", "of": [{"type": "hung", "object": hang.mug, "peg": p} for p in PEGS]})
        if others:
            success.append({"type": "max_force", "objects": list(others), "limit_n": 20.0})
        if n == 1 and parsed.hangs[0].peg is not None:  # the words single-mug tasks always had
            prompt = f"hang the {descriptions[hung[0]]} on {descriptions[parsed.hangs[0].peg]}"
        else:
            prompt = ", then ".join(f"hang {descriptions[h.mug]} on "
                                    f"{descriptions[h.peg] if h.peg is not None else 'a gold peg of the mug tree'}"
                                    for h in parsed.hangs)
        open_peg = any(h.peg is None for h in parsed.hangs)
        context = [p for p in PEGS if open_peg or p in {h.peg for h in parsed.hangs}]
        return TaskSpec.model_validate({
            "name": f"mug_tree_{variant}_{seed}", "prompt": prompt,
            "scene": scene, "targets": hung, "context": context, "irrelevant": list(others),
            "descriptions": descriptions, "success": {"type": "all", "of": success},
            "constraints": ConstraintsSpec(max_force_n=20.0, joint_limits=True),
            "clock": ClockSpec(num_frames=int(round((SCRIPT_HANG_S * n + SETTLE_S) * 24.0)) + 1, fps=24.0),
            "horizon_s": SCRIPT_HANG_S * n,
        })

    def symbols(self, task: TaskSpec, poses_W: Mapping[str, F]) -> SymbolicDomain:
        """The hand-written symbolic mug tree (:data:`PDDL`) with the facts of the twin's state
        ``poses_W`` (entity -> ``X_WO`` ``(4, 4)``): ``hang`` (and ``hang-any``) where the task
        predicate ``hung`` holds for a mug and a peg in that state, ``ontable`` for a mug that
        does not hang and stands upright on the table, ``free`` for a peg nothing hangs on,
        ``handempty`` (the arm starts open). Which mug fits which peg is not a fact here: the
        ``can-place`` calls are the learned library's."""
        names = [o.name for o in task.scene.objects]
        pose7 = np.stack([np.concatenate([poses_W[n][:3, 3], matrix_to_quat(np.asarray(poses_W[n], float)[:3, :3])]) for n in names])
        mugs = [n for n in names if n.startswith("mug")]
        facts = ["(handempty)"]
        taken: set[str] = set()
        for mug in mugs:
            hung = [p for p in sorted(PEGS) if p not in taken
                    and evaluate(HungPredicate(type="hung", object=mug, peg=p), task, names, pose7[None, None]).passed[0]]
            if hung:
                facts += [f"(hang {mug} {hung[0]})", f"(hang-any {mug})"]
                taken.add(hung[0])
                continue
            X = np.asarray(poses_W[mug], float)
            upright = float(X[2, 2]) >= math.cos(math.radians(15.0))
            if upright and X[2, 3] - task.scene.table.height <= 0.5 * MUGS[mug_kind(mug)][0] + 0.01:
                facts.append(f"(ontable {mug})")
        facts += [f"(free {p})" for p in sorted(PEGS) if p not in taken]
        objects = {m: "mug" for m in mugs} | {p: "peg" for p in sorted(PEGS)}
        return SymbolicDomain(PDDL, objects, tuple(facts))

    # --- the scripted teleoperator --------------------------------------------------------------

    def script(self, task: TaskSpec, goal: str) -> tuple[F, F, tuple[SkillSegment, ...]]:
        kinematics = RobotKinematics.load(task.scene.robot.name)
        script, segments = hang_script(task, Goal.parse(goal), home_tcp(task, kinematics)[:3].copy())
        q, gripper = script_trajectory(task, script, kinematics)
        return q, gripper, segments


TRANSIT_Z = 0.45
"""TCP height of the transit from one hung mug to the next mug (m): the hand clears the trunk, the
pegs and the mugs hung on them."""
OUTSIDE_M = (0.08, 0.05, 0.02)
"""How far beyond where the opening lines up with a peg the hand comes down in a goal of several
mugs (m), the first one clear of the things on the table (:data:`STANDING_CLEARANCE_M`)."""
STANDING_CLEARANCE_M = {True: 0.075, False: 0.1}
"""Least distance of a carried mug's axis from a mug (True) or the obstacle (False) on the table (m)."""
SCRIPT_HANG_S = 12.0
"""Horizon per hang of a goal (s): the scripted teleoperator's pick-and-hang takes 10.9 s (the
later ones of a goal a little longer, :func:`hang_script`)."""
SETTLE_S = 8.0
"""Clock beyond the horizon (s): a mug hung last swings for several seconds before it rests."""
STAGING_M = 0.24
"""How far in front of the trunk (towards the robot) the hand passes on its way to a peg (m)."""
CARRY_Z = 0.22
"""Least TCP height while carrying a mug across the table (m): its bottom clears a standing tall mug."""
GRASP_TURN_RAD = 0.25 * math.pi
"""The fingers' closing line turned this far from the mug's y, away from the handle: it keeps
the hand clear of the trunk and the finger off the handle."""
MUG_SPACING_M = 0.16
"""Least distance between two mugs' axes on the table (m): the turned hand fits between them."""
GRASP_BELOW_RIM_M = 0.02
"""The TCP's depth below the rim in the grasp (m)."""
THREAD_DEPTH = 0.62
"""Where on the peg the handle's opening ends up, as a fraction of the peg's length from its root."""
APPROACH_BEYOND_TIP_M = 0.03
"""How far beyond the peg's tip the opening lines up before sliding on (m)."""


def tree_yaw(scene: SceneSpec) -> float:
    """The tree's yaw (rad), read off its pegs' directions (the tree faces the robot at 0)."""
    X = np.zeros(2)
    for peg, (_, azimuth) in PEGS.items():
        out = quat_to_matrix(np.asarray(scene.object(peg).pose[3:]))[:2, 2]
        facing = math.atan2(out[1], out[0]) - azimuth - math.pi
        X += [math.cos(facing), math.sin(facing)]
    return math.atan2(X[1], X[0])


def _tcp_rotvec(yaw: float) -> F:
    """The world-frame turn (rotation vector) of the home TCP orientation about world z by ``yaw``."""
    return np.array([0.0, 0.0, yaw])


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def hang_script(task: TaskSpec, goal: Goal, start: F) -> tuple[Script, tuple[SkillSegment, ...]]:
    """The TCP script that hangs ``goal``'s mugs on their pegs in the order written (every peg
    named: the script does not choose), and its skills: per mug ``pick[MUG]`` (from the start,
    or where the previous mug's ``place`` ended, until the gripper command has closed) and
    ``place[MUG,PEG]`` (until the command has let go; the last one to the end, the retreat
    included). Each hang starts where the previous one ended (:func:`_hang_moves`)."""
    open_pegs = [str(h) for h in goal.hangs if h.peg is None]
    if open_pegs:
        raise BadInputError(f"mug_tree: the scripted teleoperator hangs mugs on named pegs, not {', '.join(open_pegs)}",
                            "name every peg, e.g. hang(mug_short, peg_low_1) & hang(mug_tall, peg_high_1)")
    script = Script(start)
    segments: list[SkillSegment] = []
    fps, horizon = task.clock.fps, task.clock.num_frames

    def frame_at(t: float) -> int:
        return min(horizon - 1, int(math.ceil(t * fps)))

    mark = 0
    for k, hang in enumerate(goal.hangs):
        assert hang.peg is not None
        standing = None
        if len(goal.hangs) > 1:  # the things on the table while this mug is carried: (xy, least distance of the mug's axis)
            moved = {h.mug for h in goal.hangs[:k + 1]}
            standing = [(np.asarray(o.pose[:2], float), STANDING_CLEARANCE_M[o.name.startswith("mug")])
                        for o in task.scene.objects if (o.name.startswith("mug") or o.name == "obstacle") and o.name not in moved]
        low = [h.peg for h in goal.hangs if h.peg is not None and h.peg.startswith("peg_low")]
        away_from = next((p for p in low if p != hang.peg), None) if hang.peg in low else None
        pick_end, let_go = _hang_moves(script, task.scene, hang, first=k == 0, standing=standing, away_from=away_from)
        split = frame_at(pick_end)
        segments.append(SkillSegment("pick", mark, split, (hang.mug,), hang.mug))
        end = horizon if k == len(goal.hangs) - 1 else frame_at(let_go)
        segments.append(SkillSegment("place", split, end, (hang.mug, hang.peg), hang.peg))
        mark = end
    return script, tuple(segments)


def _hang_moves(script: Script, scene: SceneSpec, hang: Hang, first: bool = True,
                standing: list[tuple[F, float]] | None = None, away_from: str | None = None) -> tuple[float, float]:
    """Append to ``script`` the moves that hang ``hang.mug`` on ``hang.peg``; the times (s on the
    script's clock) when the gripper command has closed on the mug and when it has let go.

    Path: above the mug, down, close, up to the carry height, to a point in front of the trunk
    (never through the tree), down to the peg's height there, to a point 8 cm further out than
    where the handle's opening lines up with the peg beyond its tip, in to that point, along the peg onto it, down until the top bar
    rests on the peg, open, up out of the mug, back along the peg, up."""
    assert hang.peg is not None
    mug, peg = scene.object(hang.mug), scene.object(hang.peg)
    shape = mug.shape
    if not (isinstance(shape, BucketShape) and shape.handle is not None):
        raise BadInputError(f"mug_tree: '{hang.mug}' is not a mug (a bucket with a handle)")
    handle = shape.handle
    mug_at = np.asarray(mug.pose[:3], float)
    R_WO = quat_to_matrix(np.asarray(mug.pose[3:], float))
    mug_yaw = math.atan2(R_WO[1, 0], R_WO[0, 0])
    R_WP = quat_to_matrix(np.asarray(peg.pose[3:], float))
    out = R_WP[:, 2]
    # The mug's y along the peg (the handle's opening faces along it): the mug's yaw is the
    # peg's heading plus or minus 90 deg, whichever turns the hand least. The TCP's yaw equals
    # the mug's, which puts the fingers' closing line (TCP y) along the mug's y.
    heading = math.atan2(out[1], out[0])
    hang_yaw = min((heading + 0.5 * math.pi, heading - 0.5 * math.pi), key=lambda a: abs(_wrap(a - mug_yaw)))
    if away_from is not None:
        # A mug on the other low peg too: the mug's body (at -x of its handle) on the side
        # away from that peg, where the hand stays clear of it and its mug.
        away = np.asarray(peg.pose[:2], float) - np.asarray(scene.object(away_from).pose[:2], float)
        hang_yaw = max((heading + 0.5 * math.pi, heading - 0.5 * math.pi),
                       key=lambda a: -math.cos(a) * away[0] - math.sin(a) * away[1])
    hang_yaw = mug_yaw + _wrap(hang_yaw - mug_yaw)
    grasp_dz = 0.5 * shape.height - GRASP_BELOW_RIM_M  # the TCP on the mug's axis, below the rim
    opening_O = np.array([shape.radius_at(handle.center_z) + 0.5 * (handle.reach - handle.thickness), 0.0, handle.center_z])
    c, s_ = math.cos(hang_yaw), math.sin(hang_yaw)
    R_hang = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    tcp_at_opening = R_hang @ (np.array([0.0, 0.0, grasp_dz]) - opening_O)  # TCP minus opening centre, in W
    root = np.asarray(peg.pose[:3], float) - 0.5 * PEG_LENGTH * out
    through = root + THREAD_DEPTH * PEG_LENGTH * out + tcp_at_opening  # TCP with the peg through the opening
    ahead = through + (1.0 - THREAD_DEPTH) * PEG_LENGTH * out + APPROACH_BEYOND_TIP_M * out
    drop = 0.5 * handle.height - handle.thickness - PEG_RADIUS - 0.004  # the top bar down onto the peg
    rested = through - [0.0, 0.0, drop]
    trunk = np.asarray(scene.object("tree").pose[:2], float)
    yaw = tree_yaw(scene)
    front = np.array([*(trunk - STAGING_M * np.array([math.cos(yaw), math.sin(yaw)])), ahead[2]])
    carry_z = max(float(ahead[2]), CARRY_Z)
    grasp = mug_at + np.array([0.0, 0.0, grasp_dz])
    turn = GRASP_TURN_RAD
    rot_grasp, rot_hang = np.array([0.0, 0.0, mug_yaw + turn]), np.array([0.0, 0.0, hang_yaw + turn])

    if first:
        script.move("approach", grasp + [0.0, 0.0, 0.1], 1.4, rotvec=rot_grasp)
    else:
        # From the previous peg: straight up to above the tree and its pegs, across, down to
        # above the mug (a straight line from the peg would sweep the hand through the pegs).
        last = script.segments[-1].position
        script.move("rise", [last[0], last[1], max(float(last[2]), TRANSIT_Z)], 0.5)
        script.move("transit", [grasp[0], grasp[1], max(float(last[2]), TRANSIT_Z)], 1.2, rotvec=rot_grasp)
        script.move("approach", grasp + [0.0, 0.0, 0.1], 0.8)
    script.move("descend", grasp, 0.8).close(0.5)
    pick_end = script.grasps[-1][0] + GRIPPER_RAMP_S  # the command has closed the gripper
    script.move("lift", [grasp[0], grasp[1], carry_z], 0.9)
    script.move("carry", [front[0], front[1], carry_z], 1.1, rotvec=0.5 * (rot_grasp + rot_hang))
    if standing is None:
        script.move("down", front, 0.6, rotvec=rot_hang)
        outside = ahead + 0.08 * np.array([out[0], out[1], 0.0]) / np.linalg.norm(out[:2])
        script.move("to_peg", outside, 0.8)
    else:
        # Things still standing on the table may stand where the hand comes down to a low
        # peg: it comes down above the place in front of the peg's tip (the largest offset
        # of OUTSIDE_M clear of them), not in front of the trunk.
        horizontal = np.array([out[0], out[1], 0.0]) / np.linalg.norm(out[:2])
        offset = next((d for d in OUTSIDE_M if all(np.linalg.norm((ahead + d * horizontal)[:2] - xy) >= clearance
                                                      for xy, clearance in standing)), OUTSIDE_M[-1])
        outside = ahead + offset * horizontal
        if outside[2] < carry_z:
            script.move("over", [outside[0], outside[1], carry_z], 0.8, rotvec=rot_hang).move("down", outside, 0.6)
        else:
            script.move("down", front, 0.6, rotvec=rot_hang).move("to_peg", outside, 0.8)
    script.move("align", ahead, 0.5)
    script.move("thread", through, 1.2)
    script.move("lower", rested, 0.6).open(0.6)
    script.move("clear", rested + [0.0, 0.0, 0.05], 0.6)
    script.move("back", rested + [0.0, 0.0, 0.05] + 0.1 * np.array([out[0], out[1], 0.0]), 0.7)
    script.move("retreat", rested + [0.0, 0.0, 0.15] + 0.1 * np.array([out[0], out[1], 0.0]), 0.6)
    let_go = script.grasps[-1][1] + GRIPPER_RAMP_S
    return pick_end, let_go
