"""Engine-independent geometry: every scene object lowered to convex parts.

Physics engines collide convex shapes well and concave ones badly, so a simulator plugin never
interprets an object's description itself: it asks :func:`object_parts` for the object's
convex parts, each a primitive or a convex mesh with its pose ``X_OP`` in the object frame
``O``, and builds one collision geom per part. Primitive sizes follow the scene format: full
extents, not half extents. Primitives are one part centred on ``O``; parametric containers
are lowered by :mod:`caster_core.containers` (hollow: the cavity is outside every part);
meshes by :mod:`caster_core.meshes` (the convex hull, or a convex decomposition).

Also here: which points a part contains, part volumes and an object's approximate volume and
centre of mass, bounding boxes in ``W``, and the signed-distance queries (through ``coal``,
Pinocchio's collision library) that the scene checks use.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError
from caster_core.geometry import invert_pose, pose_to_matrix, transform_points
from caster_core.scene import (
    CONTAINER_TYPES,
    BoxShape,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    MeshShape,
    ObjectSpec,
    SphereShape,
    TableSpec,
)

F = NDArray[np.float64]
PartKind = Literal["box", "cylinder", "capsule", "sphere", "ellipsoid", "mesh"]
IDENTITY = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class GeomPart:
    """One convex part of an object.

    ``size`` by kind (metres): box ``(x, y, z)`` full edge lengths; cylinder ``(radius,
    height)``; capsule ``(radius, length)`` of the cylindrical part along z; sphere
    ``(radius,)``; ellipsoid ``(a, b, c)`` semi-axes; mesh ``()`` with ``vertices`` ``(N, 3)``
    (the vertices of a convex hull) in the part frame. ``X_OP`` is ``[x, y, z, qw, qx, qy,
    qz]``, the part frame in the object frame; cylinders and capsules lie along the part's z.
    """

    kind: PartKind
    size: tuple[float, ...]
    X_OP: tuple[float, ...] = IDENTITY
    vertices: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        if (self.kind == "mesh") != (self.vertices is not None):
            raise ValueError("a mesh part needs vertices, and only a mesh part has them")

    @functools.cached_property
    def matrix_OP(self) -> F:
        """``X_OP`` as a read-only ``(4, 4)`` matrix, computed once per part."""
        X = pose_to_matrix(np.asarray(self.X_OP, float))
        X.flags.writeable = False
        return X

    @functools.cached_property
    def collision_geometry(self) -> Any:
        """The part's ``coal`` geometry in its own frame, built once per part and shared by
        every :class:`PlacedPart` of it."""
        return _coal_geometry(self)


# --- lowering -----------------------------------------------------------------------------------


def shape_parts(shape: Any, base_dir: Path | None = None) -> tuple[GeomPart, ...]:
    """The convex parts of a scene shape, in the object frame ``O``; a relative mesh path
    resolves against ``base_dir`` (default: the working directory)."""
    if isinstance(shape, BoxShape):
        return (GeomPart("box", tuple(shape.size)),)
    if isinstance(shape, CylinderShape):
        return (GeomPart("cylinder", (shape.radius, shape.height)),)
    if isinstance(shape, CapsuleShape):
        return (GeomPart("capsule", (shape.radius, shape.length)),)
    if isinstance(shape, SphereShape):
        return (GeomPart("sphere", (shape.radius,)),)
    if isinstance(shape, EllipsoidShape):
        return (GeomPart("ellipsoid", tuple(shape.radii)),)
    if isinstance(shape, MeshShape):
        from caster_core.meshes import mesh_convex_pieces

        path = shape.path if shape.path.is_absolute() or base_dir is None else Path(base_dir) / shape.path
        return _mesh_parts(mesh_convex_pieces(path, shape.scale, shape.convex_decomposition, shape.resolution, shape.max_parts))
    if getattr(shape, "type", None) in CONTAINER_TYPES:
        from caster_core.containers import container_parts

        return container_parts(shape)
    raise TypeError(f"unknown shape {type(shape).__name__}")


_MESH_PARTS: dict[int, tuple[tuple[F, ...], tuple[GeomPart, ...]]] = {}


def _mesh_parts(pieces: tuple[F, ...]) -> tuple[GeomPart, ...]:
    """One mesh part per convex piece; the same parts for the same (cached) pieces, so that
    their collision geometry is built once."""
    held = _MESH_PARTS.get(id(pieces))
    if held is not None and held[0] is pieces:
        return held[1]
    parts = tuple(GeomPart("mesh", (), vertices=piece) for piece in pieces)
    if len(_MESH_PARTS) >= 64:
        _MESH_PARTS.clear()
    _MESH_PARTS[id(pieces)] = (pieces, parts)
    return parts


def object_parts(obj: ObjectSpec, base_dir: Path | None = None) -> tuple[GeomPart, ...]:
    """The convex parts of ``obj``, in its frame ``O``. A relative mesh path resolves against
    ``base_dir`` (a scene loaded from a file already has absolute paths). A missing or
    unreadable mesh is a :class:`BadInputError` naming the object and ``shape.path``."""
    try:
        return shape_parts(obj.shape, base_dir)
    except MissingFileError as exc:
        raise MissingFileError(f"object '{obj.name}': shape.path: {exc.message}", exc.hint) from exc
    except BadInputError as exc:
        raise type(exc)(f"object '{obj.name}': shape: {exc.message}", exc.hint) from exc


# --- points, volumes, bounds ----------------------------------------------------------------------


def part_contains(part: GeomPart, points_O: F, tolerance: float = 1e-9) -> NDArray[np.bool_]:
    """Which points ``(N, 3)`` (object frame, m) lie in ``part`` (boundary included)."""
    p = transform_points(invert_pose(np.asarray(part.X_OP, float)), np.asarray(points_O, float).reshape(-1, 3))
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    s = part.size
    if part.kind == "box":
        return np.all(np.abs(p) <= 0.5 * np.asarray(s) + tolerance, axis=1)
    if part.kind == "cylinder":
        return (np.hypot(x, y) <= s[0] + tolerance) & (np.abs(z) <= 0.5 * s[1] + tolerance)
    if part.kind == "capsule":
        zc = np.clip(z, -0.5 * s[1], 0.5 * s[1])
        return np.sqrt(x * x + y * y + (z - zc) ** 2) <= s[0] + tolerance
    if part.kind == "sphere":
        return np.linalg.norm(p, axis=1) <= s[0] + tolerance
    if part.kind == "ellipsoid":
        return np.sum((p / np.asarray(s)) ** 2, axis=1) <= 1.0 + tolerance
    from caster_core.meshes import hull_halfspaces, inside_hull

    return inside_hull(*hull_halfspaces(part.vertices), p, tolerance)


def parts_contain(parts: tuple[GeomPart, ...] | list[GeomPart], points_O: F) -> NDArray[np.bool_]:
    """Which points ``(N, 3)`` (object frame) lie in at least one of ``parts``."""
    points_O = np.asarray(points_O, float).reshape(-1, 3)
    inside = np.zeros(len(points_O), dtype=bool)
    for part in parts:
        inside |= part_contains(part, points_O)
    return inside


def part_volume(part: GeomPart) -> float:
    """Volume of one part (m^3)."""
    s = part.size
    if part.kind == "box":
        return float(np.prod(s))
    if part.kind == "cylinder":
        return math.pi * s[0] ** 2 * s[1]
    if part.kind == "capsule":
        return math.pi * s[0] ** 2 * s[1] + 4.0 / 3.0 * math.pi * s[0] ** 3
    if part.kind == "sphere":
        return 4.0 / 3.0 * math.pi * s[0] ** 3
    if part.kind == "ellipsoid":
        return 4.0 / 3.0 * math.pi * float(np.prod(s))
    from caster_core.meshes import hull_volume

    return hull_volume(part.vertices)


def mass_properties(parts: tuple[GeomPart, ...] | list[GeomPart]) -> tuple[float, F]:
    """Approximate volume (m^3) and centre of mass ``(3,)`` in ``O`` of a uniform-density
    object made of ``parts``: the sum over parts (overlaps between parts count twice; the
    lowerings keep them small)."""
    from caster_core.meshes import hull_mass_properties

    total, moment = 0.0, np.zeros(3)
    for part in parts:
        if part.kind == "mesh":
            volume, centre_P = hull_mass_properties(part.vertices)
        else:
            volume, centre_P = part_volume(part), np.zeros(3)
        centre_O = transform_points(np.asarray(part.X_OP, float), centre_P[None])[0]
        total += volume
        moment += volume * centre_O
    return total, (moment / total if total > 0 else moment)


def part_aabb(part: GeomPart, X_WO: F | None = None) -> tuple[F, F]:
    """Lower and upper corners ``(3,)`` of an axis-aligned box in ``W`` that holds ``part``
    on an object at ``X_WO`` ``(4, 4)`` (default: identity, i.e. in ``O``); exact for boxes,
    meshes and spheres, tight for the other primitives."""
    return _placed_aabb((np.eye(4) if X_WO is None else np.asarray(X_WO, float)) @ part.matrix_OP, part)


def _placed_aabb(X_WP: F, part: GeomPart) -> tuple[F, F]:
    """:func:`part_aabb` of ``part`` placed at ``X_WP`` ``(4, 4)``, the part frame in ``W``."""
    R, t = X_WP[:3, :3], X_WP[:3, 3]
    s = part.size
    if part.kind == "mesh":
        points = part.vertices @ R.T + t
        return points.min(axis=0), points.max(axis=0)
    if part.kind == "box":
        half = np.abs(R) @ (0.5 * np.asarray(s))
    elif part.kind == "sphere":
        half = np.full(3, s[0])
    elif part.kind == "ellipsoid":
        half = np.sqrt((R * R) @ (np.asarray(s) ** 2))
    else:  # cylinder or capsule along the part's z: a disc or a sphere swept along the axis
        axis = R[:, 2]
        length = 0.5 * s[1]
        if part.kind == "cylinder":
            half = np.abs(axis) * length + s[0] * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
        else:
            half = np.abs(axis) * length + s[0]
    return t - half, t + half


def object_aabb(obj: ObjectSpec, X_WO: F | None = None, base_dir: Path | None = None) -> tuple[F, F]:
    """Lower and upper corners ``(3,)`` in ``W`` of ``obj`` at ``X_WO`` ``(4, 4)``
    (default: its ``pose``; for a hinged object pass :func:`caster_core.scene.initial_poses`)."""
    if X_WO is None:
        X_WO = pose_to_matrix(np.asarray(obj.pose, float))
    boxes = [part_aabb(part, X_WO) for part in object_parts(obj, base_dir)]
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


# --- collision queries (coal) ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlacedPart:
    """A part at its pose in ``W``, ready for distance queries (its part's collision geometry
    is built on the first query that gets past the boxes)."""

    part: GeomPart
    X_WP: F
    lower: F
    upper: F

    @property
    def geometry(self) -> Any:
        return self.part.collision_geometry

    def transform(self) -> Any:
        import coal

        return coal.Transform3s(np.ascontiguousarray(self.X_WP[:3, :3]), np.ascontiguousarray(self.X_WP[:3, 3]))


def _coal_geometry(part: GeomPart) -> Any:
    import coal

    s = part.size
    if part.kind == "box":
        return coal.Box(*s)
    if part.kind == "cylinder":
        return coal.Cylinder(s[0], s[1])
    if part.kind == "capsule":
        return coal.Capsule(s[0], s[1])
    if part.kind == "sphere":
        return coal.Sphere(s[0])
    if part.kind == "ellipsoid":
        return coal.Ellipsoid(*s)
    from caster_core.meshes import _coal_hull

    return _coal_hull(np.asarray(part.vertices, float))


def place_parts(parts: tuple[GeomPart, ...] | list[GeomPart], X_WO: F) -> list[PlacedPart]:
    """``parts`` of an object at ``X_WO`` ``(4, 4)`` in ``W``."""
    placed = []
    X_WO = np.asarray(X_WO, float)
    for part in parts:
        X_WP = X_WO @ part.matrix_OP
        lower, upper = _placed_aabb(X_WP, part)
        placed.append(PlacedPart(part, X_WP, lower, upper))
    return placed


def placed_aabb(placed: list[PlacedPart]) -> tuple[F, F]:
    """Lower and upper corners ``(3,)`` in ``W`` of placed parts."""
    return np.min([p.lower for p in placed], axis=0), np.max([p.upper for p in placed], axis=0)


def signed_distance(a: PlacedPart, b: PlacedPart) -> float:
    """Distance (m) between two placed parts; negative = penetration depth."""
    import coal

    result = coal.DistanceResult()
    return float(coal.distance(a.geometry, a.transform(), b.geometry, b.transform(), coal.DistanceRequest(), result))


def penetration_depth(a: list[PlacedPart], b: list[PlacedPart], margin: float = 0.0) -> float:
    """The deepest interpenetration (m) of any part of ``a`` with any part of ``b``; 0 when
    no two parts overlap. Part pairs whose boxes are ``margin`` apart are skipped."""
    if not a or not b:
        return 0.0
    lower_a, upper_a = np.array([p.lower for p in a]), np.array([p.upper for p in a])
    lower_b, upper_b = np.array([p.lower for p in b]), np.array([p.upper for p in b])
    apart = (np.any(lower_a[:, None] > upper_b[None] + margin, axis=2)
             | np.any(lower_b[None] > upper_a[:, None] + margin, axis=2))
    deepest = 0.0
    for i, j in zip(*np.nonzero(~apart), strict=True):
        deepest = max(deepest, -signed_distance(a[i], b[j]))
    return deepest


#: How far below the table top the slab that stands for the table reaches (m).
TABLE_SLAB_M = 1.0


def table_part(table: TableSpec) -> PlacedPart:
    """The table top as a box in ``W``: its footprint, from the top down :data:`TABLE_SLAB_M`."""
    X_WT = np.eye(4)
    X_WT[:3, 3] = (table.center[0], table.center[1], table.height - 0.5 * TABLE_SLAB_M)
    return place_parts([GeomPart("box", (table.size[0], table.size[1], TABLE_SLAB_M))], X_WT)[0]


def depth_below_table(placed: list[PlacedPart], table: TableSpec) -> float:
    """How deep (m) the placed parts sink into the table top within its footprint; 0 when
    they are on or above it or beside the table."""
    return penetration_depth(placed, [table_part(table)])
