"""Scripted reference trajectories of the ``paper`` tasks.

Each task has a script of tool-centre-point (TCP) waypoints in ``W``: approach, grasp, lift,
carry, place / pour / push / draw, release, retreat. Waypoints are read off the task's scene
(object poses and sizes), so a moved object moves its script. A segment goes from the previous
waypoint to the next with a cosine speed profile (zero speed at both ends); the orientation is
the home TCP orientation (pointing down) turned by a world-frame rotation vector, interpolated
linearly (exact for turns about one axis); the pours' side grasp is not such a turn, and its
script interpolates the shortest turn between waypoints instead. The gripper follows
one :class:`caster_core.trajectory.GripperSchedule` per grasp. The path is sampled on the task
clock (``clock.num_frames`` frames at ``clock.fps``; the script ends by ``horizon_s`` and its
last waypoint is held to the end) and turned
into joint targets by :meth:`caster_core.kinematics.RobotKinematics.solve_ik`, warm-started
along the path from the home configuration. Nothing welds: the twin's friction grasp must
hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from caster_core.cavities import container_cavity
from caster_core.errors import CasterError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    matrix_to_quat,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    rotvec_from_quat,
    transform_points,
)
from caster_core.kinematics import RobotKinematics
from caster_core.predicates import TraceMatchesPredicate
from caster_core.scene import initial_poses
from caster_core.specs import TaskSpec
from caster_core.trajectory import GripperSchedule

F = NDArray[np.float64]

GRIPPER_RAMP_S = 0.25
"""How long the gripper takes to close or open in the references (s)."""


@dataclass
class Segment:
    """A move to ``position`` (m, W) and ``rotvec`` (rad, a world-frame turn of the home TCP
    orientation) taking ``duration_s``. With ``joint_seed`` ``(J,)`` (rad) the move is made in
    joint space (see :meth:`Script.joint_move`)."""

    name: str
    position: F
    rotvec: F
    duration_s: float
    joint_seed: F | None = None


@dataclass
class Script:
    """A TCP path from ``start`` (position in W, m) as segments, and the grasps as
    ``(close_s, open_s)`` pairs on the task clock."""

    start: F
    segments: list[Segment] = field(default_factory=list)
    grasps: list[list[float]] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """The script's length (s)."""
        return float(sum(s.duration_s for s in self.segments))

    def _last(self) -> tuple[F, F]:
        if self.segments:
            return self.segments[-1].position, self.segments[-1].rotvec
        return self.start, np.zeros(3)

    def move(self, name: str, position: F | list[float] | tuple[float, ...], duration_s: float, rotvec: F | None = None) -> Script:
        """Go to ``position`` (keeping the orientation unless ``rotvec`` is given)."""
        _, last_rot = self._last()
        rot = last_rot if rotvec is None else np.asarray(rotvec, float)
        self.segments.append(Segment(name, np.asarray(position, float), rot, float(duration_s)))
        return self

    def joint_move(self, name: str, position: F | list[float] | tuple[float, ...], duration_s: float, rotvec: F,
                   joint_seed: F | list[float] | tuple[float, ...]) -> Script:
        """Go to ``position`` and ``rotvec`` in joint space: :func:`script_trajectory` solves
        the IK of this waypoint from ``joint_seed`` ``(J,)`` (rad) instead of from the path
        before it, moves the joints there on the cosine profile, and warm-starts the rest of
        the path from that solution. The way to change IK branch (a wrist that must turn over
        between a top grasp and a level one) in free space; the TCP path during the move is
        whatever the joints give, so the space around it must be clear."""
        self.segments.append(Segment(name, np.asarray(position, float), np.asarray(rotvec, float), float(duration_s),
                                     np.asarray(joint_seed, float)))
        return self

    def wait(self, name: str, duration_s: float) -> Script:
        """Hold the current pose for ``duration_s``."""
        position, rot = self._last()
        self.segments.append(Segment(name, position, rot, float(duration_s)))
        return self

    def close(self, hold_s: float = 0.5) -> Script:
        """Start closing the gripper now and hold still for ``hold_s``."""
        self.grasps.append([self.duration_s, math.inf])
        return self.wait("close", hold_s)

    def open(self, hold_s: float = 0.4) -> Script:
        """Start opening the gripper now and hold still for ``hold_s``."""
        if not self.grasps or math.isfinite(self.grasps[-1][1]):
            raise ValueError("open() without a preceding close()")
        self.grasps[-1][1] = self.duration_s
        return self.wait("open", hold_s)

    def sample(self, fps: float, num_frames: int) -> tuple[F, F, F]:
        """Positions ``(T, 3)``, rotation vectors ``(T, 3)`` and gripper targets ``(T,)`` at
        ``t_k = k / fps``; after the script ends the last waypoint is held."""
        times = np.arange(num_frames) / fps
        positions = np.repeat(self.start[None], num_frames, axis=0)
        rotvecs = np.zeros((num_frames, 3))
        t0, p0, r0 = 0.0, self.start, np.zeros(3)
        for seg in self.segments:
            t1 = t0 + seg.duration_s
            inside = times >= t0
            s = np.clip((times[inside] - t0) / max(seg.duration_s, 1e-9), 0.0, 1.0)
            s = 0.5 * (1.0 - np.cos(np.pi * s))
            positions[inside] = p0 + (seg.position - p0) * s[:, None]
            rotvecs[inside] = r0 + (seg.rotvec - r0) * s[:, None]
            t0, p0, r0 = t1, seg.position, seg.rotvec
        gripper = np.zeros(num_frames)
        for close_s, open_s in self.grasps:
            gripper += GripperSchedule(close_s=close_s, open_s=open_s, ramp_s=GRIPPER_RAMP_S).command(times)
        return positions, rotvecs, np.clip(gripper, 0.0, 1.0)


class Scene:
    """Read-only access to a task's initial object poses and shapes."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self.poses = initial_poses(task.scene)

    def at(self, name: str) -> F:
        """The initial position ``(3,)`` of object ``name`` in W (m)."""
        return self.poses[name][:3, 3].copy()

    def shape(self, name: str):  # noqa: ANN201 - one of the scene's shape models
        return self.task.scene.object(name).shape

    @property
    def table_z(self) -> float:
        return float(self.task.scene.table.height)


# --- the scripts ----------------------------------------------------------------------------------

LIFT_Z = 0.18  # carry height of the TCP above the table (m)


def _pick(script: Script, grasp: F, lift_z: float = LIFT_Z, approach_m: float = 0.1) -> Script:
    """Approach above ``grasp``, descend, close, lift straight up to ``lift_z``."""
    above = grasp + [0.0, 0.0, approach_m]
    script.move("approach", above, 1.0).move("descend", grasp, 0.7).close(0.5)
    return script.move("lift", [grasp[0], grasp[1], lift_z], 0.8)


def _place(script: Script, release: F, lift_z: float = LIFT_Z, carry_s: float = 1.0) -> Script:
    """Carry at ``lift_z`` to above ``release``, lower, open, retreat upwards."""
    script.move("carry", [release[0], release[1], lift_z], carry_s).move("lower", release, 0.7).open(0.4)
    return script.move("retreat", release + [0.0, 0.0, 0.1], 0.6)


def _pick_and_place(sc: Scene, start: F, target: str, grasp_dz: float, destination: F) -> Script:
    script = Script(start)
    grasp = sc.at(target) + [0.0, 0.0, grasp_dz]
    return _place(_pick(script, grasp), destination)


def _banana_in_pan(sc: Scene, start: F) -> Script:
    pan = sc.at("pan")
    bottom = pan[2] - sc.shape("pan").wall_height / 2 + sc.shape("pan").bottom_thickness
    radius = sc.shape("banana").radius
    return _pick_and_place(sc, start, "banana", 0.002, np.array([pan[0], pan[1], bottom + radius + 0.015]))


def _block_in_basket(sc: Scene, start: F) -> Script:
    basket = sc.at("basket")
    bottom = basket[2] - (sc.shape("basket").inner_size[2] + sc.shape("basket").wall_thickness) / 2 + sc.shape("basket").wall_thickness
    half = sc.shape("block").size[2] / 2
    return _pick_and_place(sc, start, "block", 0.0, np.array([basket[0], basket[1], bottom + half + 0.015]))


def _plate_orange(sc: Scene, start: F) -> Script:
    plate = sc.at("plate")
    top = plate[2] - sc.shape("plate").height / 2 + sc.shape("plate").thickness
    radius = sc.shape("orange").radius
    return _pick_and_place(sc, start, "orange", 0.0, np.array([plate[0], plate[1], top + radius + 0.008]))


def _pile_blocks(sc: Scene, start: F) -> Script:
    script = Script(start)
    base = sc.at("blue_block")
    edge = sc.shape("blue_block").size[2]
    for k, name in enumerate(("green_block", "red_block"), start=1):
        _pick(script, sc.at(name), lift_z=LIFT_Z)
        _place(script, base + [0.0, 0.0, k * edge + 0.004], lift_z=LIFT_Z)
    return script


def _stack_bowl(sc: Scene, start: F) -> Script:
    small, big = sc.shape("small_bowl"), sc.shape("big_bowl")
    rim = sc.at("small_bowl") + [0.0, small.radius - small.thickness / 2, small.height / 2 - 0.012]
    # Set the small bowl down with its base 1 cm above the big bowl's inner bottom.
    drop_z = sc.at("big_bowl")[2] - big.height / 2 + big.thickness + 0.01 + small.height - 0.012
    dest = sc.at("big_bowl") + [0.0, small.radius - small.thickness / 2, 0.0]
    dest[2] = drop_z
    return _place(_pick(Script(start), rim, lift_z=0.2), dest, lift_z=0.2)


def _cover_bucket(sc: Scene, start: F) -> Script:
    bucket, knob = sc.shape("bucket"), sc.shape("knob")
    knob_offset = sc.at("knob")[2] - sc.at("lid")[2]  # the knob's centre above the lid's
    grasp = sc.at("knob") + [0.0, 0.0, knob.size[2] / 2 - 0.012]
    lid_half = sc.shape("lid").height / 2
    lid_z = sc.at("bucket")[2] + bucket.height / 2 + lid_half + 0.006
    dest = np.array([*sc.at("bucket")[:2], lid_z + knob_offset + knob.size[2] / 2 - 0.012])
    return _place(_pick(Script(start), grasp, lift_z=0.25), dest, lift_z=0.25)


def _close_lid(sc: Scene, start: F) -> Script:
    """Push the open lid (it leans towards the robot) over its hinge with closed fingers; it
    falls shut by itself."""
    lid = sc.task.scene.object("lid")
    hinge_x = sc.poses["chest"][:3, 3][0] + lid.attached.anchor[0]
    hinge_z = sc.poses["chest"][:3, 3][2] + lid.attached.anchor[2]
    push_z = hinge_z + 0.11
    y = sc.at("lid")[1]
    script = Script(start).close(0.3)
    script.move("behind", [hinge_x - 0.09, y, push_z + 0.03], 1.0).move("down", [hinge_x - 0.09, y, push_z], 0.5)
    script.move("push", [hinge_x + 0.07, y, push_z], 1.5).wait("fall", 0.8)
    return script.move("retreat", [hinge_x + 0.07, y, push_z + 0.1], 0.6)


def _pick_without_collision(sc: Scene, start: F) -> Script:
    block = sc.at("block")
    dest = np.array([0.42, 0.18, block[2]])
    script = _pick(Script(start), block, lift_z=0.26, approach_m=0.2)
    return _place(script, dest + [0.0, 0.0, 0.004], lift_z=0.26, carry_s=1.2)


def _toast_bread(sc: Scene, start: F) -> Script:
    bread, toaster = sc.shape("bread"), sc.shape("toaster")
    grasp_dz = bread.size[2] / 2 - 0.016  # the TCP below the bread's top edge
    across = toaster.slots * toaster.slot_size[1] + (toaster.slots - 1) * toaster.slot_gap
    slot_y = sc.at("toaster")[1] - across / 2 + toaster.slot_size[1] / 2
    slot_bottom = sc.at("toaster")[2] + toaster.size[2] / 2 - toaster.slot_size[2]
    dest = np.array([sc.at("toaster")[0], slot_y, slot_bottom + bread.size[2] / 2 + 0.006 + grasp_dz])
    lift_z = sc.at("toaster")[2] + toaster.size[2] / 2 + bread.size[2] / 2 + grasp_dz + 0.03
    script = _pick(Script(start), sc.at("bread") + [0.0, 0.0, grasp_dz], lift_z=lift_z)
    script.move("carry", [dest[0], dest[1], lift_z], 1.2).move("insert", dest, 1.0).open(0.4)
    return script.move("retreat", dest + [0.0, 0.0, 0.1], 0.6)


def _draw_on_whiteboard(sc: Scene, start: F) -> Script:
    """Pick the marker near its top (the fingers closing across the stroke, so the grasp centres
    the marker on the line), touch the stroke's start, draw it, lift off."""
    height = sc.shape("marker").size[2]
    grasp_dz = height / 2 - 0.02  # TCP 2 cm below the marker's top
    board_top = sc.at("whiteboard")[2] + sc.shape("whiteboard").size[2] / 2
    tip_to_tcp = height / 2 + grasp_dz
    path = _stroke_in_world(sc)
    z = board_top + tip_to_tcp  # the tip just touching the board: pressing drags and tilts the marker in the hand
    script = _pick(Script(start), sc.at("marker") + [0.0, 0.0, grasp_dz], lift_z=0.24)
    script.move("to_start", [path[0, 0], path[0, 1], 0.24], 1.2).move("touch", [path[0, 0], path[0, 1], z], 0.8)
    for i, point in enumerate(path[1:]):
        script.move(f"draw_{i}", [point[0], point[1], z], 2.0 / (len(path) - 1))
    return script.move("lift_off", [path[-1, 0], path[-1, 1], 0.2], 0.6)


def _stroke_in_world(sc: Scene) -> F:
    """The ``trace_matches`` stroke of the task's success predicate as points ``(N, 3)`` in W
    on the surface's top face."""
    found: list[TraceMatchesPredicate] = []

    def visit(node: object) -> None:
        if isinstance(node, TraceMatchesPredicate):
            found.append(node)
        for child in getattr(node, "of", ()) if isinstance(getattr(node, "of", None), tuple) else [getattr(node, "of", None)]:
            if child is not None:
                visit(child)

    visit(sc.task.success)
    if not found:
        raise CasterError(f"task '{sc.task.name}': its success predicate has no trace_matches stroke")
    trace = found[0]
    half_z = sc.shape(trace.surface).size[2] / 2
    points_S = np.array([[x, y, half_z] for x, y in trace.stroke])
    return transform_points(matrix_to_pose(sc.poses[trace.surface]), points_S)


class SlerpScript(Script):
    """A :class:`Script` whose orientation follows the shortest turn between waypoints (slerp),
    with the same cosine speed profile. The pour's side grasp is not a turn about one axis of
    the home orientation, which is all that the linear rotation-vector interpolation of
    :meth:`Script.sample` follows exactly; its tilt, a turn about one world axis from there,
    is then exact too."""

    def sample(self, fps: float, num_frames: int) -> tuple[F, F, F]:
        positions, rotvecs, gripper = super().sample(fps, num_frames)
        times = np.arange(num_frames) / fps
        t0, q0 = 0.0, np.array([1.0, 0.0, 0.0, 0.0])
        for seg in self.segments:
            q1 = quat_from_rotvec(seg.rotvec)
            inside = times >= t0
            s = np.clip((times[inside] - t0) / max(seg.duration_s, 1e-9), 0.0, 1.0)
            rotvecs[inside] = rotvec_from_quat(_slerp(q0, q1, 0.5 * (1.0 - np.cos(np.pi * s))))
            t0, q0 = t0 + seg.duration_s, q1
        return positions, rotvecs, gripper


def _slerp(q0: F, q1: F, s: F) -> F:
    """Quaternions ``(len(s), 4)`` along the shortest turn from ``q0`` (s = 0) to ``q1`` (s = 1)."""
    q1 = q1 if float(np.dot(q0, q1)) >= 0.0 else -q1
    relative = quat_multiply(q1, q0 * np.array([1.0, -1.0, -1.0, -1.0]))  # q1 q0^-1, a world-frame turn
    return quat_multiply(quat_from_rotvec(np.outer(s, rotvec_from_quat(relative))), q0)


HOME_TCP_AXES = np.diag([1.0, -1.0, -1.0])
"""The home TCP orientation in W as columns x, y, z: pointing down, fingers closing along y."""


def _turn(axes: F) -> F:
    """The world-frame rotation vector that turns the home TCP orientation into ``axes`` (columns x, y, z)."""
    return rotvec_from_quat(matrix_to_quat(axes @ HOME_TCP_AXES.T))


def _about(axis: F, angle: float) -> F:
    """Rotation matrix of ``angle`` (rad) about the unit ``axis``."""
    return quat_to_matrix(quat_from_rotvec(np.asarray(axis, float) * angle))


def _pour(sc: Scene, start: F, vessel: str, into: str, tilt_rad: float = 2.1, grasp_frac: float = 0.5,
          reach_m: float = 0.01, lip_above_m: float = 0.015, lip_short_m: float = 0.03, approach_s: float = 1.0,
          lift_s: float = 0.5, carry_s: float = 0.8, tilt_s: float = 1.4, hold_s: float = 0.5,
          untilt_s: float = 0.6) -> Script:
    """Side grasp of ``vessel`` (a bucket), tilt about the fingers' closing line, pour into ``into``.

    ``d`` is the horizontal direction from ``vessel`` to ``into``, ``u = z x d`` the tilt axis.
    The hand comes in level along ``d`` from the side away from ``into``, fingers closing along
    ``u`` at ``grasp_frac`` of the vessel's height, the TCP ``reach_m`` past its axis; it lifts,
    carries the vessel upright to 3 cm above where it pours, then turns it by ``tilt_rad``
    about ``u`` through the TCP (the mouth towards ``into``) while lowering it those 3 cm,
    holds, and turns it back. The pour point is chosen so that at full tilt the lip (the rim's
    point towards ``d``, its lowest) is ``lip_above_m`` above ``into``'s rim and ``lip_short_m``
    short of its axis: the spheres slide over the lip and drop a few centimetres; the far wall
    of ``into`` catches those that leave fast. At full tilt the hand is above the vessel, out of
    the stream and clear of ``into`` (a top grasp puts it over the mouth, so the pour has to
    happen high). The fingers close along the tilt axis, so what holds the vessel's turn is the
    pads' torsional friction; grasping at mid-height, near the vessel's centre of mass, keeps
    the moment it has to hold small."""
    shape = sc.shape(vessel)
    height, lip_r = float(shape.height), float(shape.radius_top)
    centre, target = sc.at(vessel), sc.at(into)
    d = np.array([target[0] - centre[0], target[1] - centre[1], 0.0])
    d /= np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    u = np.cross(z, d)  # a turn by +angle about u moves the mouth (z) towards d
    grasp_axes = np.stack([z, -u, d], axis=1)  # TCP axes x, y (fingers' closing line), z (approach) in W
    grasp_rot = _turn(grasp_axes)
    grasp = centre + (grasp_frac - 0.5) * height * z + reach_m * d
    tilt = _about(u, tilt_rad)
    tcp_to_lip = (lip_r - reach_m) * d + (1.0 - grasp_frac) * height * z  # upright, in W
    lip = target - lip_short_m * d
    lip[2] = target[2] + float(container_cavity(sc.task.scene.object(into)).rim_z) + lip_above_m
    pour_at = lip - tilt @ tcp_to_lip
    above = pour_at + [0.0, 0.0, 0.03]
    script = SlerpScript(start)
    script.move("approach", grasp - 0.09 * d + [0.0, 0.0, 0.03], approach_s, rotvec=grasp_rot)
    script.move("reach", grasp, 0.6).close(0.5)
    script.move("lift", [grasp[0], grasp[1], max(above[2], grasp[2] + 0.08)], lift_s)
    script.move("carry", above, carry_s)
    script.move("tilt", pour_at, tilt_s, rotvec=_turn(tilt @ grasp_axes)).wait("pour", hold_s)
    script.move("untilt", pour_at + [0.0, 0.0, 0.02], untilt_s, rotvec=grasp_rot)
    return script


SCRIPTS: dict[str, Callable[[Scene, F], Script]] = {
    "banana_in_pan": _banana_in_pan,
    "block_in_basket": _block_in_basket,
    "close_lid": _close_lid,
    "cover_bucket": _cover_bucket,
    "draw_on_whiteboard": _draw_on_whiteboard,
    "pick_without_collision": _pick_without_collision,
    "pile_blocks": _pile_blocks,
    "plate_orange": _plate_orange,
    "pour_cup": lambda sc, start: _pour(sc, start, "cup", "bowl"),
    "pour_kettle": lambda sc, start: _pour(sc, start, "kettle", "mug"),
    "stack_bowl": _stack_bowl,
    "toast_bread": _toast_bread,
}


def script_for(task: TaskSpec, kinematics: RobotKinematics) -> Script:
    """The TCP script of ``task``, starting at the home TCP position."""
    if task.name not in SCRIPTS:
        raise CasterError(f"task '{task.name}' has no reference script", f"scripted tasks: {', '.join(sorted(SCRIPTS))}")
    return SCRIPTS[task.name](Scene(task), home_tcp(task, kinematics)[:3].copy())


def reference_trajectory(task: TaskSpec) -> tuple[F, F]:
    """Joint targets ``(T, J)`` (rad) and gripper targets ``(T,)`` in [0, 1] of ``task``'s
    scripted reference on the task's clock (``T = clock.num_frames`` at ``clock.fps``); raises
    :class:`CasterError` when the script outlasts ``horizon_s`` or a waypoint has no IK solution."""
    kinematics = RobotKinematics.load(task.scene.robot.name)
    return script_trajectory(task, script_for(task, kinematics), kinematics)


def home_tcp(task: TaskSpec, kinematics: RobotKinematics) -> F:
    """The home TCP pose ``X_WT`` ``(7,)`` of ``task``'s robot."""
    return compose_poses(np.asarray(task.scene.robot.base_pose, float), kinematics.tcp_pose(kinematics.home))


def script_trajectory(task: TaskSpec, script: Script, kinematics: RobotKinematics) -> tuple[F, F]:
    """Joint targets ``(T, J)`` and gripper targets ``(T,)`` of ``script`` on ``task``'s clock
    (IK warm-started along the path from home; a :meth:`Script.joint_move` interpolates the
    joints to the IK solution from its seed and warm-starts the rest from there); raises
    :class:`CasterError` when the script outlasts ``horizon_s`` or a waypoint has no IK
    solution."""
    if script.duration_s > task.horizon_s + 1e-9:
        raise CasterError(f"task '{task.name}': its script takes {script.duration_s:.2f} s, longer than horizon_s = {task.horizon_s} s")
    fps, num_frames = task.clock.fps, task.clock.num_frames
    positions, rotvecs, gripper = script.sample(fps, num_frames)
    X_WB = np.asarray(task.scene.robot.base_pose, float)
    q_home_WT = home_tcp(task, kinematics)[3:]
    quats = quat_multiply(quat_from_rotvec(rotvecs), np.broadcast_to(q_home_WT, (num_frames, 4)))
    X_WT = np.concatenate([positions, quats], axis=1)
    X_BT = compose_poses(invert_pose(X_WB), X_WT)
    times = np.arange(num_frames) / fps
    q = np.zeros((num_frames, kinematics.num_joints))
    success = np.ones(num_frames, bool)
    first, q_start, t0 = 0, kinematics.home, 0.0
    for seg in script.segments:
        t1 = t0 + seg.duration_s
        if seg.joint_seed is not None:
            f0 = min(int(np.searchsorted(times, t0, side="right")) - 1, num_frames - 1)  # the last frame at or before t0
            f1 = min(int(np.searchsorted(times, t1, side="left")), num_frames - 1)  # the first frame at or after t1
            if f0 >= first:
                done = kinematics.solve_ik(X_BT[first:f0 + 1], q_start, restarts=4)
                q[first:f0 + 1], success[first:f0 + 1] = done.q, done.success
            end = kinematics.solve_ik(X_BT[f1], seg.joint_seed, restarts=4)
            s = np.clip((times[f0:f1 + 1] - t0) / max(seg.duration_s, 1e-9), 0.0, 1.0)
            s = 0.5 * (1.0 - np.cos(np.pi * s))
            q[f0:f1 + 1] = q[f0] + (end.q[0] - q[f0]) * s[:, None]
            success[f0:f1 + 1] = True
            success[f1] = bool(end.success[0])
            first, q_start = f1 + 1, end.q[0]
        t0 = t1
    if first < num_frames:
        rest = kinematics.solve_ik(X_BT[first:], q_start, restarts=4)
        q[first:], success[first:] = rest.q, rest.success
    if not success.all():
        bad = np.flatnonzero(~success)
        raise CasterError(f"task '{task.name}': no IK solution for the script at frames {bad[:5].tolist()}"
                          f"{' ...' if len(bad) > 5 else ''}", "the scripted waypoints leave the Panda's reach")
    return q, gripper
