"""Grasps for a parallel-jaw gripper on a scene object's geometry, and the choice of one.

A grasp is ``X_OT``: the tool-centre-point frame ``T`` in the object frame ``O``. The TCP
convention is the one of :mod:`caster_core.trajectory` and the Panda URDF (``panda_hand_tcp``):
the TCP's z axis points along the approach, out of the hand towards the object (a top-down
TCP has z along -z of ``W``, :data:`~caster_core.trajectory.TOP_DOWN_ROTVEC`), the fingers
close along its y axis, and the TCP sits between the finger pads, about at their centre.

:func:`grasp_candidates` lists the grasps of one object, mostly top-down: it finds the object axis that
points up at the object's pose and closes the fingers across a horizontal dimension that fits
the gripper's opening (boxes, ellipsoids and meshes across their bounding box axes; standing
cylinders, capsules and spheres in 12 directions around the axis; lying cylinders and
capsules across and along the axis), with the TCP :data:`GRASP_DEPTH_M` below the top (never
so deep that the palm reaches the top, nor so low that the pads reach the table); open
containers (pan, bowl, bucket, basket, tray) by their rim, from outside when they are narrow
enough (a cup), and a pan by its handle; an upright bucket (a cup, a kettle) also from the side,
level, at its centre. Each candidate has a width and a score in [0, 1] (see
:func:`grasp_candidates`).

:func:`rank_grasps` (and :func:`choose_grasp`, its first) keeps the candidates whose approach from above is collision-plausible
(the open fingers swept in from the pre-grasp, and the palm at the grasp, clear of the
table and the other objects) and which inverse kinematics reaches at the start pose, preferring
those that leave a filled container's mouth free, whose hand stays clear of everything else
along the object's path, that are reachable all along it and inside a parameterization's
rotation bounds.
It also tries the objects hinged to the one it grasps (a knob on a lid), whose grasps carry
the object along.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_angle,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    rotvec_from_quat,
)
from caster_core.kinematics import RobotKinematics
from caster_core.scene import (
    BasketShape,
    BowlShape,
    BoxShape,
    BucketShape,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    ObjectSpec,
    PanShape,
    SceneSpec,
    SphereShape,
    TrayShape,
    initial_poses,
)
from caster_core.shapes import GeomPart, object_parts, part_aabb, penetration_depth, place_parts, table_part
from caster_core.trajectory import TrajectoryParameterization, as_pose

__all__ = [
    "FINGER_CLEARANCE_M",
    "GRASP_DEPTH_M",
    "GraspCandidate",
    "GraspChoice",
    "PANDA_MAX_OPENING_M",
    "RIM_DEPTH_M",
    "choose_grasp",
    "grasp_candidates",
    "rank_grasps",
    "gripper_max_opening_m",
]

F = NDArray[np.float64]
GraspKind = Literal["top", "rim", "handle", "side"]

# --- the Panda hand (panda_description URDF, collision boxes), in the TCP frame -------------

PANDA_MAX_OPENING_M = 0.08
"""Largest distance between the Panda's finger pads (m): two prismatic fingers of 0..0.04 m."""

FINGER_CLEARANCE_M = 0.005
"""Free space left between each open finger pad and the object (m): a grasp fits when its
width is at most ``max_opening - 2 * FINGER_CLEARANCE_M``."""

GRASP_DEPTH_M = 0.025
"""How far below the object's top the TCP goes for a top-down grasp (m), at most half the
object's height (a 5 cm cube is held at its centre, as the reference scripts do)."""

RIM_DEPTH_M = 0.012
"""How far below a container's rim the TCP goes for a rim or handle grasp (m; the reference
script of ``stack_bowl`` uses 12 mm)."""

PAD_REACH_M = 0.0095
"""How far the finger pads reach past the TCP along the approach (m): the rubber tip is 18.5 mm
tall, centred 0.3 mm past ``panda_hand_tcp``."""

PALM_OFFSET_M = 0.040
"""Distance (m) from the TCP back to the underside of the hand, along the approach: the fingers
start 45 mm behind the TCP; 5 mm are added for the hand's mesh."""

TABLE_CLEARANCE_M = 0.003
"""Least height of the pads' tips above the object's support (the table top) at the grasp (m)."""

_PAD_SIZE_X_M = 0.0175
"""Finger width across the closing direction (m)."""

_FINGER_THICKNESS_M = 0.020
"""Finger thickness along the closing direction (m), the pad and the slanted finger behind it."""

_FINGER_LENGTH_M = 0.0545
"""Finger length along the approach, from the hand to the pad tips (m)."""

_PALM_SIZE_M = (0.065, 0.21, 0.065)
"""The hand's box (m): x, y (the closing direction, the full width of the hand) and height."""

_PALM_CENTRE_M = PALM_OFFSET_M + 0.5 * _PALM_SIZE_M[2]
"""Distance (m) from the TCP back to the centre of the hand's box, along the approach."""

_AROUND = 12
"""Closing directions tried around a round object's axis (every 30 degrees)."""

_RIM_SITES = 8
"""Rim points tried around a round container (every 45 degrees)."""

SIDE_REACH_M = 0.01
"""How far past a vessel's axis the TCP goes for a side grasp at most (m; the pours' reference
scripts use 10 mm), less where the palm would otherwise come closer than
:data:`FINGER_CLEARANCE_M` to the wall."""

_SCORE_WEIGHTS = (0.4, 0.4, 0.2)
"""Weights of the width, top-down and centre terms of a candidate's score."""


def gripper_max_opening_m(kinematics: RobotKinematics | None = None) -> float:
    """The largest pad-to-pad opening (m): ``2 * finger_open_m`` of the robot description,
    or :data:`PANDA_MAX_OPENING_M` without one."""
    if kinematics is None:
        return PANDA_MAX_OPENING_M
    return 2.0 * float(kinematics.description.finger_open_m)


# --- candidates -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GraspCandidate:
    """One grasp of an object.

    ``X_OT`` ``(7,)`` the TCP in the object frame; ``width_m`` the object's extent between the
    pads (m); ``depth_m`` how far below the object's top (or rim) along the up direction the
    TCP sits (m); ``kind`` ``"top"`` (across the body), ``"rim"`` (across a container wall) or
    ``"handle"``; ``score`` in [0, 1], higher is better (see :func:`grasp_candidates`);
    ``approach_W`` ``(3,)`` the TCP's z axis in ``W`` at the pose the candidate was made for;
    ``part`` the object the fingers close on when it is not the object itself (a knob hinged
    to a lid: :func:`choose_grasp` also tries the objects attached to the one it grasps),
    ``None`` otherwise.
    """

    X_OT: F
    width_m: float
    depth_m: float
    kind: GraspKind
    score: float
    approach_W: F
    part: str | None = None

    def __post_init__(self) -> None:
        for name in ("X_OT", "approach_W"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "width_m", float(self.width_m))
        object.__setattr__(self, "depth_m", float(self.depth_m))
        object.__setattr__(self, "score", float(self.score))


@dataclass(frozen=True)
class _Site:
    """A grasp before scoring: TCP position ``p`` (3,), up direction ``u`` (3,) and closing
    direction ``c`` (3,), all in ``O``; width and depth in m; horizontal offset from the
    object's centre (m) and the object's largest horizontal half extent (m)."""

    p: tuple[float, float, float]
    u: tuple[float, float, float]
    c: tuple[float, float, float]
    width: float
    depth: float
    kind: GraspKind
    offset: float
    half_extent: float


def _tcp_rotation(u: F, c: F) -> F:
    """``R_OT`` (3, 3): z along ``-u`` (the approach, down into the object), y along ``c``."""
    z = -u / np.linalg.norm(u)
    y = c - np.dot(c, z) * z
    y = y / np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def _unit(i: int, sign: float = 1.0) -> F:
    e = np.zeros(3)
    e[i] = sign
    return e


def _top_depth(top_m: float, centre_above_support_m: float) -> float:
    """TCP depth below a top ``top_m`` above the centre (m): :data:`GRASP_DEPTH_M` capped at
    the centre, at the palm's reach and so that the pad tips stay clear of the support (the
    centre being ``centre_above_support_m`` above it)."""
    palm = PALM_OFFSET_M - FINGER_CLEARANCE_M
    support = top_m + centre_above_support_m - PAD_REACH_M - TABLE_CLEARANCE_M
    return max(0.0, min(GRASP_DEPTH_M, top_m, palm, support))


def _box_sites(half: F, centre: F, up_O: F, height_above_support: float) -> list[_Site]:
    """Top-down sites of a box of half extents ``half`` (3,) centred at ``centre`` (3,) in O."""
    i = int(np.argmax(np.abs(up_O)))
    u = _unit(i, math.copysign(1.0, up_O[i]))
    depth = _top_depth(float(half[i]), height_above_support)
    p = centre + u * (half[i] - depth)
    horizontal = float(max(half[j] for j in range(3) if j != i))
    sites = []
    for j in range(3):
        if j == i:
            continue
        for sign in (1.0, -1.0):
            sites.append(_Site(tuple(p), tuple(u), tuple(_unit(j, sign)), 2.0 * float(half[j]), depth, "top", 0.0, horizontal))
    return sites


def _around(u: F) -> list[F]:
    """:data:`_AROUND` unit directions perpendicular to ``u`` (3,), evenly around it."""
    a = np.cross(u, _unit(int(np.argmin(np.abs(u)))))
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    return [math.cos(t) * a + math.sin(t) * b for t in np.arange(_AROUND) * (2.0 * math.pi / _AROUND)]


def _round_sites(radius: float, half_length: float, cap: bool, up_O: F, height_above_support: float) -> list[_Site]:
    """Sites of a cylinder (``cap=False``) or capsule (``cap=True``) along z of O with
    ``radius`` and half length ``half_length`` of the straight part (m)."""
    z = _unit(2)
    if abs(float(up_O[2])) >= math.cos(math.pi / 4):  # standing: across the axis, all around
        u = _unit(2, math.copysign(1.0, up_O[2]))
        top = half_length + (radius if cap else 0.0)
        depth = _top_depth(top, height_above_support)
        # A capsule's dome is narrower than its straight part above z = half_length.
        height = top - depth
        width = 2.0 * radius if (not cap or height <= half_length) else 2.0 * math.sqrt(max(radius**2 - (height - half_length) ** 2, 0.0))
        p = u * height
        return [_Site(tuple(p), tuple(u), tuple(c), width, depth, "top", 0.0, radius) for c in _around(u)]
    # Lying: the up direction is the horizontal one nearest W's z; across the axis at the axis'
    # height (the widest section) and, when it fits, along the axis.
    u = up_O - up_O[2] * z
    u /= np.linalg.norm(u)
    depth = _top_depth(radius, height_above_support)
    chord = 2.0 * math.sqrt(max(radius**2 - (radius - depth) ** 2, 0.0))
    across = np.cross(z, u)
    sites = []
    for shift in (0.0, 0.5 * half_length, -0.5 * half_length):
        p = u * (radius - depth) + z * shift
        for sign in (1.0, -1.0):
            sites.append(_Site(tuple(p), tuple(u), tuple(sign * across), chord, depth, "top", abs(shift), half_length + radius))
    length = 2.0 * half_length + (2.0 * radius if cap else 0.0)
    for sign in (1.0, -1.0):
        sites.append(_Site(tuple(u * (radius - depth)), tuple(u), tuple(sign * z), length, depth, "top", 0.0, half_length + radius))
    return sites


def _sphere_sites(radius: float, up_O: F, height_above_support: float) -> list[_Site]:
    u = up_O / np.linalg.norm(up_O)
    depth = _top_depth(radius, height_above_support)
    width = 2.0 * math.sqrt(max(radius**2 - (radius - depth) ** 2, 0.0))
    p = u * (radius - depth)
    return [_Site(tuple(p), tuple(u), tuple(c), width, depth, "top", 0.0, radius) for c in _around(u)]


def _rim_sites(shape: Any) -> list[_Site]:
    """Rim (and handle) sites of an upright open container, in its frame (z up)."""
    u = _unit(2)
    sites: list[_Site] = []
    if isinstance(shape, PanShape | BowlShape | BucketShape):
        if isinstance(shape, PanShape):
            outer, thickness, height = shape.radius, shape.wall_thickness, shape.wall_height
        elif isinstance(shape, BowlShape):
            outer, thickness, height = shape.radius, shape.thickness, shape.height
        else:
            outer, thickness, height = shape.radius_top, shape.thickness, shape.height
        rho = outer - 0.5 * thickness
        depth = min(RIM_DEPTH_M, height - thickness)
        for k in range(_RIM_SITES):
            angle = 2.0 * math.pi * k / _RIM_SITES
            radial = np.array([math.cos(angle), math.sin(angle), 0.0])
            p = radial * rho + u * (0.5 * height - depth)
            sites.append(_Site(tuple(p), tuple(u), tuple(radial), thickness, depth, "rim", rho, outer))
        if isinstance(shape, PanShape) and shape.handle_length > 0:
            depth = 0.5 * shape.handle_thickness
            for along in (0.5, 0.8):
                p = np.array([shape.radius + along * shape.handle_length, 0.0, 0.5 * height - depth])
                for sign in (1.0, -1.0):
                    sites.append(_Site(tuple(p), tuple(u), (0.0, sign, 0.0), shape.handle_width, depth, "handle",
                                       float(p[0]), shape.radius + shape.handle_length))
        return sites
    if isinstance(shape, BasketShape):
        inner, thickness = shape.inner_size, shape.wall_thickness
        outer_height = inner[2] + thickness
    else:  # TrayShape
        thickness = shape.thickness
        inner = (shape.size[0] - 2 * thickness, shape.size[1] - 2 * thickness, shape.height - thickness)
        outer_height = shape.height
    depth = min(RIM_DEPTH_M, inner[2])
    z = 0.5 * outer_height - depth
    half_outer = max(0.5 * inner[0] + thickness, 0.5 * inner[1] + thickness)
    for axis in (0, 1):
        wall = 0.5 * (inner[axis] + thickness)
        for sign in (1.0, -1.0):
            normal = _unit(axis, sign)
            p = normal * wall + u * z
            sites.append(_Site(tuple(p), tuple(u), tuple(normal), thickness, depth, "rim", wall, half_outer))
    return sites


def _container_body_sites(shape: Any, height_above_support: float) -> list[_Site]:
    """Top-down sites across the whole body of an upright open container (a cup held from the
    outside), in its frame (z up); the width is the widest the fingers must pass, from the
    grasp height up to the rim."""
    if isinstance(shape, BasketShape | TrayShape):
        if isinstance(shape, BasketShape):
            t = shape.wall_thickness
            half = 0.5 * np.array([shape.inner_size[0] + 2 * t, shape.inner_size[1] + 2 * t, shape.inner_size[2] + t])
        else:
            half = 0.5 * np.array([shape.size[0], shape.size[1], shape.height])
        return _box_sites(half, np.zeros(3), _unit(2), height_above_support)
    if isinstance(shape, PanShape):
        radius_at, height = (lambda z: shape.radius), shape.wall_height
    elif isinstance(shape, BowlShape):
        radius_at, height = (lambda z: shape.radius), shape.height
    else:  # BucketShape: the wall is straight from radius_bottom to radius_top
        radius_at = (lambda z: shape.radius_bottom + (shape.radius_top - shape.radius_bottom) * (z / shape.height + 0.5))
        height = shape.height
    u = _unit(2)
    depth = _top_depth(0.5 * height, height_above_support)
    z = 0.5 * height - depth
    width = 2.0 * max(radius_at(z), radius_at(0.5 * height))
    return [_Site(tuple(u * z), tuple(u), tuple(c), width, depth, "top", 0.0, 0.5 * width) for c in _around(u)]


def _side_sites(shape: BucketShape, height_above_support: float) -> list[_Site]:
    """Level sites around the wall of an upright bucket (a cup, a kettle), in its frame (z up):
    the hand comes in horizontally from :data:`_AROUND` directions at the height of the
    object's centre (or higher, so the palm clears the support), fingers closing horizontally
    across the body, the TCP up to :data:`SIDE_REACH_M` past the axis. Such a grasp leaves the
    mouth free, for a vessel that is tilted to pour."""
    def radius_at(z: float) -> float:
        return shape.radius_bottom + (shape.radius_top - shape.radius_bottom) * (z / shape.height + 0.5)

    z = max(0.0, 0.5 * _PALM_SIZE_M[0] + TABLE_CLEARANCE_M - height_above_support)
    band = 0.5 * _PALM_SIZE_M[0]
    widest = max(radius_at(max(z - band, -0.5 * shape.height)), radius_at(min(z + band, 0.5 * shape.height)))
    reach = min(SIDE_REACH_M, max(0.0, PALM_OFFSET_M - FINGER_CLEARANCE_M - widest))
    r = radius_at(z)
    width = 2.0 * math.sqrt(max(r**2 - reach**2, 0.0))
    depth = 0.5 * shape.height - z
    sites = []
    for a in _around(_unit(2)):
        for sign in (1.0, -1.0):  # the hand upright or upside down about its approach
            # _tcp_rotation takes the direction against the approach as "up": here -a.
            c = sign * np.cross(_unit(2), a)
            sites.append(_Site(tuple(a * reach + _unit(2) * z), tuple(-a), tuple(c), width, depth, "side", reach, widest))
    return sites


def _bounding_box(parts: Sequence[GeomPart]) -> tuple[F, F]:
    """Centre and half extents ``(3,)`` of the parts' bounding box in O."""
    boxes = [part_aabb(part) for part in parts]
    lower = np.min([b[0] for b in boxes], axis=0)
    upper = np.max([b[1] for b in boxes], axis=0)
    return 0.5 * (lower + upper), 0.5 * (upper - lower)


def grasp_candidates(
    obj: ObjectSpec,
    X_WO: ArrayLike | None = None,
    *,
    support_height_m: float | None = None,
    max_opening_m: float = PANDA_MAX_OPENING_M,
    base_dir: Path | None = None,
) -> tuple[GraspCandidate, ...]:
    """Grasps of ``obj`` at the pose ``X_WO`` (``(7,)`` or 4x4; default its scene pose) that
    fit a gripper opening ``max_opening_m`` (m), best first.

    The object's "up" is the object axis closest to W's z at ``X_WO`` (for a sphere, W's z
    itself). The TCP approaches against it (its z axis along -up), closes across a horizontal
    dimension and sits :data:`GRASP_DEPTH_M` below the top (capped at half the height, at
    :data:`PALM_OFFSET_M` minus :data:`FINGER_CLEARANCE_M` so the palm stays clear, and so
    that the pad tips stay :data:`TABLE_CLEARANCE_M` above the support at ``support_height_m``
    in W, by default the object's own lowest point at ``X_WO``: whatever it stands on);
    upright open containers are held :data:`RIM_DEPTH_M` below the rim across the wall (8
    points around a round rim, the middle of each wall of a basket or tray; a pan also by its
    handle) and, like a body, across their whole width (its widest from the grasp height up to
    the rim) when that fits. A candidate fits
    when its width is at most ``max_opening_m - 2 * FINGER_CLEARANCE_M``; the others are left
    out. ``score = 0.4 (1 - width / usable) + 0.4 max(0, -approach_W . z_W) + 0.2 (1 -
    min(offset / half_extent, 1))``: narrow, top-down, near the object's centre (``offset``
    the grasp's horizontal distance from the centre, ``half_extent`` the object's largest
    horizontal half extent). Meshes and shapes without a dedicated rule (toasters, upturned
    containers) use the bounding box of their convex parts. Ties keep a fixed order, so the
    result is deterministic.
    """
    pose = as_pose(obj.pose if X_WO is None else X_WO, "X_WO")
    R_WO = quat_to_matrix(pose[3:])
    up_O = R_WO.T @ np.array([0.0, 0.0, 1.0])
    usable = float(max_opening_m) - 2.0 * FINGER_CLEARANCE_M
    if not usable > 0:
        raise BadInputError(f"max_opening_m = {max_opening_m} leaves no room for the {FINGER_CLEARANCE_M} m clearances",
                            "the Panda opens 0.08 m")
    X_WO_matrix = pose_to_matrix(pose)
    parts = object_parts(obj, base_dir)
    if support_height_m is None:
        support_height_m = float(min(part_aabb(part, X_WO_matrix)[0][2] for part in parts))
    centre_above_support = float(pose[2]) - float(support_height_m)
    shape = obj.shape
    if isinstance(shape, BoxShape):
        sites = _box_sites(0.5 * np.asarray(shape.size, float), np.zeros(3), up_O, centre_above_support)
    elif isinstance(shape, CylinderShape):
        sites = _round_sites(shape.radius, 0.5 * shape.height, False, up_O, centre_above_support)
    elif isinstance(shape, CapsuleShape):
        sites = _round_sites(shape.radius, 0.5 * shape.length, True, up_O, centre_above_support)
    elif isinstance(shape, SphereShape):
        sites = _sphere_sites(shape.radius, up_O, centre_above_support)
    elif isinstance(shape, EllipsoidShape):
        sites = _box_sites(np.asarray(shape.radii, float), np.zeros(3), up_O, centre_above_support)
    elif isinstance(shape, PanShape | BowlShape | BucketShape | BasketShape | TrayShape) and up_O[2] >= math.cos(math.pi / 4):
        sites = _rim_sites(shape) + _container_body_sites(shape, centre_above_support)
        if isinstance(shape, BucketShape):
            sites += _side_sites(shape, centre_above_support)
    else:
        centre, half = _bounding_box(parts)
        sites = _box_sites(half, centre, up_O, centre_above_support + float((R_WO @ centre)[2]))
    out = []
    for site in sites:
        if not 0.0 < site.width <= usable:
            continue
        u, c = np.asarray(site.u), np.asarray(site.c)
        R_OT = _tcp_rotation(u, c)
        approach_W = R_WO @ R_OT[:, 2]
        terms = (1.0 - site.width / usable, max(0.0, -float(approach_W[2])),
                 1.0 - min(site.offset / max(site.half_extent, 1e-9), 1.0))
        score = float(np.dot(_SCORE_WEIGHTS, terms))
        X_OT = np.concatenate([np.asarray(site.p, float), matrix_to_quat(R_OT)])
        out.append(GraspCandidate(X_OT=X_OT, width_m=site.width, depth_m=site.depth, kind=site.kind, score=score,
                                  approach_W=approach_W))
    order = sorted(range(len(out)), key=lambda k: -out[k].score)
    return tuple(out[k] for k in order)


# --- collision plausibility -----------------------------------------------------------------


def _gripper_boxes(X_WT_grasp: F, approach_m: float, opening_m: float, margin_m: float) -> tuple[list[GeomPart], list[GeomPart]]:
    """Boxes (in W, as parts of an identity object) of the open fingers swept from the
    pre-grasp (``approach_m`` back along the approach) to the grasp, and of the palm at the
    grasp; each grown by ``margin_m`` per side."""
    R = quat_to_matrix(X_WT_grasp[3:])
    q = X_WT_grasp[3:]
    p = X_WT_grasp[:3]
    z = R[:, 2]
    fingers = []
    length = _FINGER_LENGTH_M + approach_m
    # Along z_T the swept fingers span from the tips (PAD_REACH_M past the TCP) back to the
    # hand at the pre-grasp (approach_m + fingers' length behind).
    centre_z = PAD_REACH_M - 0.5 * length
    for side in (1.0, -1.0):
        y = side * (0.5 * opening_m + 0.5 * _FINGER_THICKNESS_M)
        centre = p + R @ np.array([0.0, y, centre_z])
        size = (_PAD_SIZE_X_M + 2 * margin_m, _FINGER_THICKNESS_M + 2 * margin_m, length + 2 * margin_m)
        fingers.append(GeomPart("box", size, (*centre, *q)))
    palm_centre = p - z * _PALM_CENTRE_M
    palm = [GeomPart("box", tuple(s + 2 * margin_m for s in _PALM_SIZE_M), (*palm_centre, *q))]
    return fingers, palm


def _collision_depth(
    scene: SceneSpec, held: ObjectSpec, X_WH: F, X_WT: F, approach_m: float, opening_m: float, margin_m: float,
    base_dir: Path | None, cache: dict[Any, Any],
) -> float:
    """Deepest overlap (m) of the swept open fingers and the palm with the table and the
    objects other than ``held`` (at their initial poses), and of the fingers and palm at the
    grasp with ``held`` itself at ``X_WH``; 0 = collision-plausible."""
    if "placed" not in cache:
        poses = initial_poses(scene)
        cache["placed"] = {o.name: place_parts(object_parts(o, base_dir), poses[o.name]) for o in scene.objects}
        cache["table"] = [table_part(scene.table)]
    fingers, palm = _gripper_boxes(X_WT, approach_m, opening_m, margin_m)
    placed = place_parts(fingers + palm, np.eye(4))
    deepest = penetration_depth(placed, cache["table"])
    for name, other in cache["placed"].items():
        if name != held.name:
            deepest = max(deepest, penetration_depth(placed, other))
    # The held object itself: only the gripper at the grasp (fingers from the TCP up), not the sweep.
    at_grasp, palm_at = _gripper_boxes(X_WT, 0.0, opening_m, margin_m)
    key = ("held", held.name, tuple(np.round(X_WH, 12)))
    if key not in cache:
        cache[key] = place_parts(object_parts(held, base_dir), pose_to_matrix(X_WH))
    own = cache[key]
    deepest = max(deepest, penetration_depth(place_parts(at_grasp + palm_at, np.eye(4)), own))
    return float(deepest)


def _box_corners(parts: Sequence[GeomPart]) -> F:
    """The corners ``(8 * len(parts), 3)`` of boxes given in one frame."""
    signs = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    out = []
    for part in parts:
        R = quat_to_matrix(np.asarray(part.X_OP[3:], float))
        out.append(np.asarray(part.X_OP[:3], float) + (signs * np.asarray(part.size, float)) @ R.T)
    return np.concatenate(out)


def _carried_depth(scene: SceneSpec, held: set[str], X_WT: F, width_m: float, cache: dict[Any, Any]) -> float:
    """Deepest overlap (m) of the closed hand (fingers ``width_m`` apart and the palm) at the
    TCP poses ``X_WT`` ``(S, 7)`` of a carry with the table and the objects not in ``held``
    at their initial poses (particles left out: they move with what holds them); 0 = the
    hand carries the object clear of everything else."""
    if len(X_WT) == 0:
        return 0.0
    if "others" not in cache:
        particles = {name for group in scene.particles for name in group.names()}
        names = [name for name in cache["placed"] if name not in particles]
        boxes = np.array([[np.min([p.lower for p in cache["placed"][name]], axis=0),
                           np.max([p.upper for p in cache["placed"][name]], axis=0)] for name in names]).reshape(-1, 2, 3)
        cache["others"] = (names, boxes)
    names, boxes = cache["others"]
    fingers, palm = _gripper_boxes(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), 0.0, width_m, 0.0)
    corners_T = _box_corners(fingers + palm)  # (24, 3) in the TCP frame
    corners_W = X_WT[:, None, :3] + np.einsum("sij,kj->ski", quat_to_matrix(X_WT[:, 3:]), corners_T)
    lower, upper = corners_W.min(axis=1), corners_W.max(axis=1)  # (S, 3) the hand's box at each pose
    deepest = max(0.0, float(cache["table"][0].upper[2] - lower[:, 2].min()))
    for k, name in enumerate(names):
        if name in held:
            continue
        overlapping = np.nonzero(np.all((lower <= boxes[k, 1]) & (upper >= boxes[k, 0]), axis=1))[0]
        for s in overlapping:
            fingers, palm = _gripper_boxes(X_WT[s], 0.0, width_m, 0.0)
            deepest = max(deepest, penetration_depth(place_parts(fingers + palm, np.eye(4)), cache["placed"][name]))
    return deepest


# --- the choice -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GraspChoice:
    """The grasp :func:`choose_grasp` picked and why.

    ``candidate`` the grasp (its ``X_OT``); ``X_WT_grasp`` ``(7,)`` the TCP at the grasp on the
    object's start pose and ``X_WT_pregrasp`` ``(7,)`` the pre-grasp ``approach_m`` back along
    the approach; ``collision_free`` the approach is collision-plausible; ``reachable_at_start``
    IK reaches pre-grasp and grasp (``None`` without kinematics); ``reachable_fraction`` of the
    checked waypoints (pre-grasp, grasp, path samples) IK reaches; ``reachable_along_path``
    every one of them; ``within_bounds`` every checked TCP pose lies inside the
    parameterization's position and rotation bounds (``None`` without one);
    ``ik_error_m`` / ``ik_error_rad`` the worst IK error over the checked waypoints;
    ``num_candidates`` how many fitting candidates there were, ``num_collision_free`` how many
    passed the collision check.
    """

    candidate: GraspCandidate
    X_WT_grasp: F
    X_WT_pregrasp: F
    collision_free: bool
    reachable_at_start: bool | None
    reachable_along_path: bool | None
    reachable_fraction: float
    within_bounds: bool | None
    ik_error_m: float
    ik_error_rad: float
    num_candidates: int
    num_collision_free: int

    def __post_init__(self) -> None:
        for name in ("X_WT_grasp", "X_WT_pregrasp"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def X_OT(self) -> F:
        """The chosen grasp ``(7,)``: the TCP in the object frame."""
        return self.candidate.X_OT


def _path_samples(path: F, count: int) -> F:
    """Up to ``count`` poses of ``path`` ``(T, 7)``, evenly spaced, first and last included."""
    T = path.shape[0]
    index = np.unique(np.round(np.linspace(0, T - 1, min(count, T))).astype(np.int64))
    return path[index]


def _within_bounds(X_WT: F, parameterization: TrajectoryParameterization) -> NDArray[np.bool_]:
    """``bool (N,)``: every pose of ``X_WT`` ``(N, K, 7)`` inside the position and rotation
    bounds of ``parameterization`` (rotations as ``rho`` of its layout, the equivalent nearest
    the bounds' centre)."""
    lower = np.asarray(parameterization.position_lower)
    upper = np.asarray(parameterization.position_upper)
    inside = np.all((X_WT[..., :3] >= lower - 1e-9) & (X_WT[..., :3] <= upper + 1e-9), axis=(-1, -2))
    ref = quat_from_rotvec(np.asarray(parameterization.rotation_reference))
    rho = rotvec_from_quat(quat_multiply(X_WT[..., 3:], quat_conjugate(ref)))
    r_low = np.asarray(parameterization.rotation_lower)
    r_high = np.asarray(parameterization.rotation_upper)
    centre = 0.5 * (r_low + r_high)
    # Among rho + 2 pi m axis, take the one nearest the centre (as encode does).
    angle = np.linalg.norm(rho, axis=-1, keepdims=True)
    axis = rho / np.where(angle < 1e-12, 1.0, angle)
    turns = np.round((np.sum(centre * axis, axis=-1, keepdims=True) - angle) / (2 * math.pi))
    rho = axis * (angle + 2 * math.pi * turns)
    inside &= np.all((rho >= r_low - 1e-9) & (rho <= r_high + 1e-9), axis=(-1, -2))
    return inside


def _candidates_with_parts(
    scene: SceneSpec, obj: ObjectSpec, X_WO: F, opening_m: float, base_dir: Path | None,
) -> tuple[list[GraspCandidate], list[tuple[str, ObjectSpec, F]]]:
    """Candidates of ``obj`` at ``X_WO`` and of the objects hinged to it (children, any depth)
    carried along rigidly, every ``X_OT`` in ``obj``'s frame, best first; and the held objects
    as ``(name, spec, X_WH)`` (``obj`` first)."""
    poses = initial_poses(scene)
    X_WO_init = matrix_to_pose(poses[obj.name])
    held: list[tuple[str, ObjectSpec, F]] = [(obj.name, obj, X_WO)]
    family = {obj.name}
    changed = True
    while changed:
        changed = False
        for other in scene.objects:
            if other.attached is not None and other.attached.parent in family and other.name not in family:
                family.add(other.name)
                X_OH = compose_poses(invert_pose(X_WO_init), matrix_to_pose(poses[other.name]))
                held.append((other.name, other, compose_poses(X_WO, X_OH)))
                changed = True
    out: list[GraspCandidate] = []
    for name, spec, X_WH in held:
        X_OH = compose_poses(invert_pose(X_WO), X_WH)
        for c in grasp_candidates(spec, X_WH, max_opening_m=opening_m, base_dir=base_dir):
            if name == obj.name:
                out.append(c)
            else:
                out.append(GraspCandidate(X_OT=compose_poses(X_OH, c.X_OT), width_m=c.width_m, depth_m=c.depth_m,
                                          kind=c.kind, score=c.score, approach_W=c.approach_W, part=name))
    order = sorted(range(len(out)), key=lambda k: -out[k].score)
    return [out[k] for k in order], held


def _holds_particles(scene: SceneSpec, obj: ObjectSpec) -> bool:
    """``obj`` is a container a particle group starts in (a cup of water)."""
    return any(group.inside == obj.name for group in scene.particles)


def _over_mouth(obj: ObjectSpec, X_OT: F, base_dir: Path | None) -> NDArray[np.bool_]:
    """``bool (N,)``: the hand of each grasp ``X_OT`` ``(N, 7)`` sits over the mouth of the
    container ``obj`` (its palm above the object's top, inside its outline). Such a hand is in
    the way of whatever is poured out, and a finger on the rim dips into the contents."""
    centre, half = _bounding_box(object_parts(obj, base_dir))
    approach_O = quat_to_matrix(X_OT[:, 3:])[:, :, 2]
    palm_O = X_OT[:, :3] - approach_O * _PALM_CENTRE_M
    offset = palm_O - centre
    return (offset[:, 2] > half[2]) & np.all(np.abs(offset[:, :2]) < half[:2], axis=1)


def _hand_below_pour(samples: F, X_WT: F) -> F:
    """``(N,)``: how far (cm, rounded; lower is better) each grasp's palm is below the highest
    any grasp reaches, above the vessel's centre, at its most tilted pose along the path;
    ``samples`` ``(S, 7)`` the vessel's poses, ``X_WT`` ``(N, S, 7)`` the grasps' TCP poses
    there. A hand above a pouring vessel is out of the stream and clear of what it pours into.
    All zeros when the vessel is never tilted past 45 degrees."""
    N = X_WT.shape[0]
    up = quat_to_matrix(samples[:, 3:])[:, 2, 2]  # z in W of the object's z axis
    s = int(np.argmin(up))
    if up[s] > math.cos(math.pi / 4):
        return np.zeros(N)
    approach = quat_to_matrix(X_WT[:, s, 3:])[:, :, 2]
    palm_height = X_WT[:, s, 2] - approach[:, 2] * _PALM_CENTRE_M - samples[s, 2]
    return np.round(100.0 * (palm_height.max() - palm_height))


def choose_grasp(
    scene: SceneSpec,
    object_name: str,
    X_WO_path: ArrayLike | None = None,
    kinematics: RobotKinematics | None = None,
    **options: Any,
) -> GraspChoice:
    """The best grasp of :func:`rank_grasps` (same arguments)."""
    return rank_grasps(scene, object_name, X_WO_path, kinematics, **options)[0]


def rank_grasps(
    scene: SceneSpec,
    object_name: str,
    X_WO_path: ArrayLike | None = None,
    kinematics: RobotKinematics | None = None,
    *,
    parameterization: TrajectoryParameterization | None = None,
    q_start: ArrayLike | None = None,
    approach_m: float = 0.10,
    path_samples: int = 40,
    collision_margin_m: float = 0.003,
    ik_tolerance_m: float = 1e-3,
    ik_tolerance_rad: float = 1e-2,
    base_dir: Path | None = None,
) -> tuple[GraspChoice, ...]:
    """The qualifying grasps of ``object_name`` for the path ``X_WO_path`` ``(T, 7)`` (or one
    pose; default: its initial scene pose), best first.

    Candidates come from :func:`grasp_candidates` at the path's first pose with the gripper's
    opening from ``kinematics`` (:func:`gripper_max_opening_m`). A candidate must be
    collision-plausible: the open fingers swept from the pre-grasp (``approach_m`` back along
    the approach) down to the grasp, and the palm at the grasp, all grown by
    ``collision_margin_m``, overlap neither the table nor another object at its initial pose,
    and the gripper at the grasp does not overlap the object itself. With ``kinematics``, IK
    (:meth:`RobotKinematics.solve_ik_batch` from ``q_start``, default home, warm-started
    along pre-grasp, grasp and ``path_samples`` evenly spaced path poses carried through the
    grasp; the base pose from ``scene.robot``; a waypoint counts as reached within
    ``ik_tolerance_m`` and ``ik_tolerance_rad``) must reach pre-grasp and grasp. Among those the
    order is: the palm not over the mouth of a container that holds particles, then the closed
    hand carried along the path clear of the table and the other objects, then reachable along
    the whole path, then inside ``parameterization``'s bounds (when given), then, for a
    container holding particles that the path tilts past 45 degrees, the palm highest above it
    at its most tilted pose (out of the stream), then the candidate's score minus ``0.1 * angle
    / pi`` of the turn from the home TCP orientation to the grasp (the wrist's work) and minus
    ``0.2`` times how much the approach points towards the robot's base (the arm would reach
    around the object); ties keep the candidates' order. Raises
    :class:`BadInputError` naming the reason when no candidate qualifies.
    """
    try:
        obj = scene.object(object_name)
    except KeyError:
        raise BadInputError(f"rank_grasps: no object named '{object_name}' in the scene",
                            f"objects: {', '.join(scene.object_names())}") from None
    if X_WO_path is None:
        path = matrix_to_pose(initial_poses(scene)[object_name])[None]
    else:
        path = np.asarray(X_WO_path, dtype=np.float64)
        if path.shape == (7,):
            path = path[None]
        if path.ndim != 2 or path.shape[1] != 7 or path.shape[0] < 1 or not np.all(np.isfinite(path)):
            raise BadInputError(f"rank_grasps: X_WO_path must be finite (T, 7) poses, got shape {path.shape}",
                                "one object pose per frame, in W")
    if not (math.isfinite(approach_m) and approach_m >= 0):
        raise BadInputError(f"rank_grasps: approach_m must be >= 0, got {approach_m}", "e.g. 0.1 m")
    opening = gripper_max_opening_m(kinematics)
    candidates, held = _candidates_with_parts(scene, obj, path[0], opening, base_dir)
    if not candidates:
        parts = [name for name, _, _ in held[1:]]
        raise BadInputError(
            f"rank_grasps: no grasp of '{object_name}'{' or ' + ', '.join(parts) if parts else ''} fits the gripper's "
            f"{opening:.3f} m opening",
            f"a grasp must be at most {opening - 2 * FINGER_CLEARANCE_M:.3f} m wide; containers are held by the rim",
        )
    N = len(candidates)
    X_OT = np.stack([c.X_OT for c in candidates])
    X_WT_grasp = compose_poses(path[0][None], X_OT)
    approach_W = quat_to_matrix(X_WT_grasp[:, 3:])[:, :, 2]
    X_WT_pre = np.concatenate([X_WT_grasp[:, :3] - approach_m * approach_W, X_WT_grasp[:, 3:]], axis=1)

    cache: dict[Any, Any] = {}
    by_name = {name: (spec, X_WH) for name, spec, X_WH in held}
    free = np.array([
        _collision_depth(scene, *by_name[c.part or object_name], X_WT_grasp[n], approach_m, opening, collision_margin_m,
                         base_dir, cache) <= 0.0
        for n, c in enumerate(candidates)
    ])
    if not np.any(free):
        raise BadInputError(
            f"rank_grasps: every one of the {N} grasps of '{object_name}' collides on the way down "
            "(the open fingers or the palm meet the table or another object)",
            "move the neighbouring objects apart, or check the object's pose",
        )
    samples = _path_samples(path, path_samples)
    X_WT_path = compose_poses(samples[None, :, :], X_OT[:, None, :])  # (N, S, 7)
    waypoints = np.concatenate([X_WT_pre[:, None], X_WT_grasp[:, None], X_WT_path], axis=1)  # (N, 2 + S, 7)
    within = _within_bounds(waypoints, parameterization) if parameterization is not None else None

    reach_start = reach_path = None
    fraction = np.ones(N)
    err_m = np.zeros(N)
    err_rad = np.zeros(N)
    wrist = np.zeros(N)
    if kinematics is not None:
        X_WB = as_pose(scene.robot.base_pose, "scene.robot.base_pose")
        q0 = kinematics.home if q_start is None else np.asarray(q_start, dtype=np.float64)
        X_BT = compose_poses(invert_pose(X_WB)[None, None], waypoints)
        ik = kinematics.solve_ik_batch(X_BT, q0, tolerance_m=ik_tolerance_m, tolerance_rad=ik_tolerance_rad)
        ok = ik.success
        reach_start = ok[:, 0] & ok[:, 1]
        reach_path = np.all(ok, axis=1)
        fraction = ok.mean(axis=1)
        err_m = ik.position_error_m.max(axis=1)
        err_rad = ik.rotation_error_rad.max(axis=1)
        X_WT_home = compose_poses(X_WB, kinematics.tcp_pose(q0))
        wrist = quat_angle(X_WT_home[None, 3:], X_WT_grasp[:, 3:])
        if not np.any(free & reach_start):
            raise BadInputError(
                f"rank_grasps: none of the {int(free.sum())} collision-free grasps of '{object_name}' is reachable "
                f"at its start pose (smallest IK error {float(np.min(err_m[free])):.3f} m)",
                "the object may be out of the arm's reach; check the robot base pose and the object's position",
            )
    # A hand that comes in towards the robot's base has the arm reach around the object.
    to_base = np.asarray(scene.robot.base_pose[:2], float) - path[0, :2]
    to_base /= max(float(np.linalg.norm(to_base)), 1e-9)
    around = np.maximum(0.0, approach_W[:, :2] @ to_base)
    rank = np.array([c.score for c in candidates]) - 0.1 * wrist / math.pi - 0.2 * around
    qualified = free if reach_start is None else free & reach_start
    if _holds_particles(scene, obj):
        over_mouth, below_pour = _over_mouth(obj, X_OT, base_dir), _hand_below_pour(samples, X_WT_path)
    else:
        over_mouth, below_pour = np.zeros(N, dtype=bool), np.zeros(N)
    held_names = set(by_name)
    carried_hits = np.array([bool(qualified[n]) and _carried_depth(scene, held_names, X_WT_path[n, 1:], c.width_m, cache) > 0.0
                             for n, c in enumerate(candidates)])
    keys = []
    for n in range(N):
        keys.append((not bool(qualified[n]),
                     bool(over_mouth[n]),
                     bool(carried_hits[n]),
                     reach_path is not None and not bool(reach_path[n]),
                     within is not None and not bool(within[n]),
                     float(below_pour[n]),
                     -float(rank[n]), n))
    def choice(n: int) -> GraspChoice:
        return GraspChoice(
            candidate=candidates[n],
            X_WT_grasp=X_WT_grasp[n],
            X_WT_pregrasp=X_WT_pre[n],
            collision_free=bool(free[n]),
            reachable_at_start=None if reach_start is None else bool(reach_start[n]),
            reachable_along_path=None if reach_path is None else bool(reach_path[n]),
            reachable_fraction=float(fraction[n]),
            within_bounds=None if within is None else bool(within[n]),
            ik_error_m=float(err_m[n]),
            ik_error_rad=float(err_rad[n]),
            num_candidates=N,
            num_collision_free=int(free.sum()),
        )

    return tuple(choice(key[-1]) for key in sorted(keys) if not key[0])
