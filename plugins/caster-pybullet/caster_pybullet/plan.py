"""Scene -> build plan: what the PyBullet worlds are made of, as plain picklable data.

A plan is computed once per scene in the simulator's process and shipped to the rollout
workers, which build their worlds from it without touching the scene format again.

Bodies. Every object whose ``attached`` is null is the base of one Bullet multibody; the objects
hinged to it (and to those, recursively) are its links, each on a revolute joint. A link's
frame ``L`` sits on its hinge axis, at the hinge ``anchor``, turned like the object's frame
``O`` at angle 0 (Bullet, like URDF, puts a joint's axis through its child link's origin); a
base's link frame is its object frame. Each link knows ``X_LO``, its object frame in ``L``.

Mass. Uniform density over the object's convex parts (:func:`caster_core.shapes.object_parts`)
scaled to ``mass_kg``; the centre of mass and the inertia tensor are summed exactly over the
parts (primitives in closed form, convex meshes through their hull), then diagonalized:
``X_LI`` is the principal inertial frame in ``L`` and ``inertia`` ``(3,)`` its moments
(kg m^2). Overlapping parts count twice (the lowerings keep overlaps small).

Bullet has no ellipsoid: an ellipsoid part becomes the convex hull of points on its surface
(:data:`ELLIPSOID_POINTS`, under 0.5 mm from the true surface for a 5 cm semi-axis); its
mass properties stay the exact ellipsoid's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, invert_pose, matrix_to_pose, matrix_to_quat, pose_to_matrix, quat_to_matrix
from caster_core.robots import RobotDescription, robot_description
from caster_core.scene import ImageTexture, ProceduralTexture, initial_poses
from caster_core.shapes import GeomPart, object_parts
from caster_core.specs import ObjectSpec, SceneSpec

F = NDArray[np.float64]

ELLIPSOID_POINTS = 400
IDENTITY7 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True, eq=False)
class PartPlan:
    """One convex part: ``kind`` as :class:`~caster_core.shapes.GeomPart` (an ellipsoid is
    already a ``mesh``), ``size`` as there, ``X_LP`` ``(7,)`` the part in its link frame,
    ``vertices`` ``(N, 3)`` of a mesh part in the part frame."""

    kind: str
    size: tuple[float, ...]
    X_LP: F
    vertices: F | None = None


@dataclass(frozen=True, eq=False)
class LinkPlan:
    """One scene object as a multibody base (``parent`` = None) or a hinged link.

    ``scene_index`` is the object's index in ``scene.objects``; ``mass_kg``; ``X_LI`` ``(7,)``
    the principal inertial frame in ``L``; ``inertia`` ``(3,)`` kg m^2; ``X_LO`` ``(7,)`` the
    object frame in ``L``. Links only: ``parent`` the index of the parent link in its body's
    ``links`` (0 = the base), ``X_PL`` ``(7,)`` this link frame in the parent's link frame at
    angle 0, ``axis_L`` ``(3,)`` the unit hinge axis in ``L``, ``range_rad``, ``damping`` (N m
    s/rad), ``hinge_friction`` (N m), ``initial_rad``."""

    name: str
    scene_index: int
    parts: tuple[PartPlan, ...]
    mass_kg: float
    X_LI: F
    inertia: F
    X_LO: F
    friction: float
    rgba: tuple[float, float, float, float]
    texture: ProceduralTexture | ImageTexture | None
    parent: int | None = None
    X_PL: F | None = None
    axis_L: F | None = None
    range_rad: tuple[float, float] = (0.0, 0.0)
    damping: float = 0.0
    hinge_friction: float = 0.0
    initial_rad: float = 0.0


@dataclass(frozen=True, eq=False)
class BodyPlan:
    """A multibody: ``links[0]`` is the base (static when ``fixed``), at ``X_WL`` ``(7,)``."""

    links: tuple[LinkPlan, ...]
    fixed: bool
    X_WL: F


@dataclass(frozen=True, eq=False)
class ScenePlan:
    """Everything a world is built from. ``movable`` lists, in ``object_names`` order, the
    ``(body, link)`` index of each movable object; ``X_WB`` ``(7,)`` is the robot base."""

    scene_json: str
    robot: RobotDescription
    X_WB: F
    table_size: tuple[float, float]
    table_center: tuple[float, float]
    table_height: float
    table_friction: float
    bodies: tuple[BodyPlan, ...]
    object_names: tuple[str, ...]
    movable: tuple[tuple[int, int], ...]
    labels: dict[int, str]


# --- mass properties ---------------------------------------------------------------------------


def _ellipsoid_points(radii: tuple[float, ...]) -> F:
    """Points ``(N, 3)`` on an ellipsoid's surface (a Fibonacci sphere, scaled)."""
    k = np.arange(ELLIPSOID_POINTS) + 0.5
    z = 1.0 - 2.0 * k / ELLIPSOID_POINTS
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    unit = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    return np.vstack([unit, [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]]]) * np.asarray(radii)


def part_mass_properties(part: GeomPart) -> tuple[float, F, F]:
    """Volume (m^3), centre ``(3,)`` and inertia tensor ``(3, 3)`` at that centre for unit
    density (kg/m^3 = 1), all in the part frame."""
    s = part.size
    if part.kind == "box":
        a, b, c = s
        v = a * b * c
        return v, np.zeros(3), np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * v / 12.0
    if part.kind == "cylinder":
        r, h = s
        v = math.pi * r * r * h
        side = v * (3 * r * r + h * h) / 12.0
        return v, np.zeros(3), np.diag([side, side, 0.5 * v * r * r])
    if part.kind == "capsule":
        r, length = s
        vc, vs = math.pi * r * r * length, 4.0 / 3.0 * math.pi * r**3
        side = vc * (length * length / 12.0 + r * r / 4.0) + vs * (0.4 * r * r + length * length / 4.0 + 3.0 * length * r / 8.0)
        return vc + vs, np.zeros(3), np.diag([side, side, 0.5 * vc * r * r + 0.4 * vs * r * r])
    if part.kind == "sphere":
        r = s[0]
        v = 4.0 / 3.0 * math.pi * r**3
        return v, np.zeros(3), np.eye(3) * 0.4 * v * r * r
    if part.kind == "ellipsoid":
        a, b, c = s
        v = 4.0 / 3.0 * math.pi * a * b * c
        return v, np.zeros(3), np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * v / 5.0
    from caster_core.meshes import _coal_hull, _unique_rows

    hull = _coal_hull(_unique_rows(np.asarray(part.vertices, float)))
    return (float(hull.computeVolume()), np.asarray(hull.computeCOM(), float).reshape(3),
            np.asarray(hull.computeMomentofInertiaRelatedToCOM(), float))


def mass_properties(parts: tuple[GeomPart, ...], mass_kg: float, X_LO: F) -> tuple[F, F]:
    """The principal inertial frame ``X_LI`` ``(7,)`` and moments ``(3,)`` kg m^2 of parts
    (in the object frame ``O``, which sits at ``X_LO`` in ``L``) of total mass ``mass_kg``."""
    props = [part_mass_properties(p) for p in parts]
    volume = sum(v for v, _, _ in props)
    if volume <= 0:
        raise BadInputError("an object's parts have no volume", "check its shape")
    density = mass_kg / volume
    X_LO_m = pose_to_matrix(X_LO)
    centres, tensors, masses = [], [], []
    for part, (v, c_P, I_P) in zip(parts, props):
        X_LP = X_LO_m @ pose_to_matrix(np.asarray(part.X_OP, float))
        R = X_LP[:3, :3]
        centres.append(X_LP[:3, :3] @ c_P + X_LP[:3, 3])
        tensors.append(density * R @ I_P @ R.T)
        masses.append(density * v)
    m = np.asarray(masses)
    c = (m[:, None] * np.asarray(centres)).sum(axis=0) / m.sum()
    inertia = np.zeros((3, 3))
    for m_i, c_i, I_i in zip(masses, centres, tensors):
        d = c_i - c
        inertia += I_i + m_i * (d @ d * np.eye(3) - np.outer(d, d))
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return np.concatenate([c, matrix_to_quat(axes)]), np.maximum(moments, 1e-12)


# --- plans -------------------------------------------------------------------------------------


def _part_plans(parts: tuple[GeomPart, ...], X_LO: F) -> tuple[PartPlan, ...]:
    out = []
    for part in parts:
        X_LP = compose_poses(X_LO, np.asarray(part.X_OP, float))
        if part.kind == "ellipsoid":
            out.append(PartPlan("mesh", (), X_LP, _ellipsoid_points(part.size)))
        elif part.kind == "mesh":
            out.append(PartPlan("mesh", (), X_LP, np.asarray(part.vertices, float)))
        else:
            out.append(PartPlan(part.kind, tuple(float(v) for v in part.size), X_LP))
    return tuple(out)


def _link(obj: ObjectSpec, index: int, X_LO: F, **hinge: object) -> LinkPlan:
    parts = object_parts(obj)
    if not parts:
        raise BadInputError(f"object '{obj.name}' has no geometry parts", "check its shape")
    X_LI, inertia = mass_properties(parts, obj.mass_kg, X_LO)
    return LinkPlan(
        name=obj.name, scene_index=index, parts=_part_plans(parts, X_LO), mass_kg=float(obj.mass_kg), X_LI=X_LI,
        inertia=inertia, X_LO=X_LO, friction=float(obj.friction), rgba=tuple(obj.rgba), texture=obj.texture, **hinge,
    )


def build_plan(scene: SceneSpec) -> ScenePlan:
    """The plan of ``scene`` (see the module docstring)."""
    robot = robot_description(scene.robot.name)
    objects = list(scene.objects)
    index = {o.name: i for i, o in enumerate(objects)}
    children: dict[str, list[ObjectSpec]] = {}
    for obj in objects:
        if obj.attached is not None:
            children.setdefault(obj.attached.parent, []).append(obj)
    bodies: list[BodyPlan] = []
    where: dict[str, tuple[int, int]] = {}
    for root in objects:
        if root.attached is not None:
            continue
        links = [_link(root, index[root.name], IDENTITY7.copy())]
        where[root.name] = (len(bodies), 0)
        queue = [(root, 0)]
        while queue:
            parent, parent_link = queue.pop(0)
            for child in children.get(parent.name, []):
                hinge = child.attached
                assert hinge is not None
                X_OpO = compose_poses(invert_pose(np.asarray(parent.pose, float)), np.asarray(child.pose, float))
                anchor = np.asarray(hinge.anchor, float)
                X_OpL = np.concatenate([anchor, X_OpO[3:]])
                X_LO = compose_poses(invert_pose(X_OpL), X_OpO)
                X_PL = compose_poses(links[parent_link].X_LO, X_OpL)
                axis_L = quat_to_matrix(X_OpO[3:]).T @ hinge.axis_unit()
                links.append(_link(
                    child, index[child.name], X_LO, parent=parent_link, X_PL=X_PL, axis_L=axis_L,
                    range_rad=(float(hinge.range_rad[0]), float(hinge.range_rad[1])), damping=float(hinge.damping),
                    hinge_friction=float(hinge.friction), initial_rad=float(hinge.initial_rad),
                ))
                where[child.name] = (len(bodies), len(links) - 1)
                queue.append((child, len(links) - 1))
        bodies.append(BodyPlan(links=tuple(links), fixed=bool(root.fixed), X_WL=np.asarray(root.pose, float)))
    movable = [o.name for o in objects if not o.fixed]
    return ScenePlan(
        scene_json=scene.model_dump_json(),
        robot=robot,
        X_WB=np.asarray(scene.robot.base_pose, float),
        table_size=tuple(scene.table.size),
        table_center=tuple(scene.table.center),
        table_height=float(scene.table.height),
        table_friction=float(scene.table.friction),
        bodies=tuple(bodies),
        object_names=tuple(movable),
        movable=tuple(where[n] for n in movable),
        labels={i + 1: o.name for i, o in enumerate(objects)},
    )


def initial_object_poses(scene: SceneSpec) -> F:
    """``(N, 7)`` every scene object's initial pose in ``W`` (hinges at their initial angles)."""
    poses = initial_poses(scene)
    return np.stack([matrix_to_pose(poses[o.name]) for o in scene.objects]) if scene.objects else np.zeros((0, 7))
