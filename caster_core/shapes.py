"""Engine-independent geometry: every scene object lowered to convex parts.

Physics engines collide convex shapes well and concave ones badly, so a simulator plugin never
interprets an object's description itself: it asks :func:`object_parts` for the object's
convex parts, each a primitive or a convex mesh with its pose ``X_OP`` in the object frame
``O``, and builds one collision geom per part. Primitive sizes follow the scene format: full
extents, not half extents.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from caster_core.specs import (
    BoxShape,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    MeshShape,
    ObjectSpec,
    SphereShape,
)

PartKind = Literal["box", "cylinder", "capsule", "sphere", "ellipsoid", "mesh"]
IDENTITY = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class GeomPart:
    """One convex part of an object.

    ``size`` by kind (metres): box ``(x, y, z)`` full edge lengths; cylinder ``(radius,
    height)``; capsule ``(radius, length)`` of the cylindrical part along z; sphere
    ``(radius,)``; ellipsoid ``(a, b, c)`` semi-axes; mesh ``()`` with ``vertices`` ``(N, 3)``
    (a convex hull) in the part frame. ``X_OP`` is ``[x, y, z, qw, qx, qy, qz]``.
    """

    kind: PartKind
    size: tuple[float, ...]
    X_OP: tuple[float, ...] = IDENTITY
    vertices: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        if (self.kind == "mesh") != (self.vertices is not None):
            raise ValueError("a mesh part needs vertices, and only a mesh part has them")


def object_parts(obj: ObjectSpec) -> tuple[GeomPart, ...]:
    """The convex parts of ``obj``, in its frame ``O``."""
    shape = obj.shape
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
        raise NotImplementedError("mesh objects are lowered by the scene-geometry work in progress")
    raise TypeError(f"object '{obj.name}': unknown shape {type(shape).__name__}")
