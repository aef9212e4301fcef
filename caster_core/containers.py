"""Parametric containers lowered to convex parts whose union is the container, hollow inside.

Every container's frame ``O`` is at the centre of its body's bounding box, z up: the
underside at ``z = -h/2``, the rim at ``z = +h/2``, round containers' axis along z, a pan's
handle along ``+x``. Parts are boxes, cylinders and convex meshes (vertices in ``O``):

- pan: a cylinder bottom, a ring of wall segments (convex prisms between two angles), a box
  handle;
- bowl: a cylinder base and a shell revolved from a quarter-ellipse profile, cut into bands
  (along the profile) x segments (around the axis), each cell the convex hull of its eight
  corners (four on the outer surface, the same four moved inwards along the profile normal by
  the thickness);
- bucket: a cylinder bottom and a ring of sloped wall segments;
- basket and tray: a bottom slab and four wall boxes;
- toaster: a block under the slots and boxes around them.

Round walls use ``segments`` around the axis (default: enough for a chord error under 1 mm,
between 16 and 64); wall segments are flat, so the cavity is smaller than the round one by at
most that error.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from caster_core.meshes import hull_vertices
from caster_core.scene import BasketShape, BowlShape, BucketShape, PanShape, ToasterShape, TrayShape
from caster_core.shapes import GeomPart

F = NDArray[np.float64]

#: Largest chord error (m) the default number of wall segments allows.
CHORD_ERROR_M = 0.001


def wall_segments(radius: float, requested: int | None = None) -> int:
    """Segments around the axis for a round wall of ``radius`` (m)."""
    if requested is not None:
        return requested
    ratio = max(-1.0, min(1.0, 1.0 - CHORD_ERROR_M / radius))
    return int(min(64, max(16, math.ceil(math.pi / max(math.acos(ratio), 1e-9)))))


def _box(size: tuple[float, float, float], centre: tuple[float, float, float]) -> GeomPart:
    return GeomPart("box", tuple(float(s) for s in size), (*(float(c) for c in centre), 1.0, 0.0, 0.0, 0.0))


def _disc(radius: float, z_low: float, z_high: float) -> GeomPart:
    return GeomPart("cylinder", (float(radius), float(z_high - z_low)), (0.0, 0.0, 0.5 * (z_low + z_high), 1.0, 0.0, 0.0, 0.0))


def revolved_shell(outer: F, inner: F, segments: int) -> list[GeomPart]:
    """Convex cells of a shell revolved about z: profiles ``(K, 2)`` of ``(r, z)`` points on
    the outer and the inner surface, matched row by row; ``segments`` cells around the axis
    per band between rows ``k`` and ``k + 1``."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    cos, sin = np.cos(angles), np.sin(angles)
    parts = []
    for k in range(len(outer) - 1):
        ring = np.vstack([outer[k:k + 2], inner[k:k + 2]])  # (4, 2): r, z
        for i in range(segments):
            points = [
                (r * cos[j], r * sin[j], z) for j in (i, i + 1) for r, z in ring
            ]
            parts.append(GeomPart("mesh", (), vertices=hull_vertices(np.array(points))))
    return parts


def pan_parts(shape: PanShape) -> list[GeomPart]:
    """Bottom disc, vertical wall ring and optional handle of a pan."""
    R, h, t = shape.radius, shape.wall_height, shape.wall_thickness
    parts = [_disc(R, -0.5 * h, -0.5 * h + shape.bottom_thickness)]
    outer = np.array([[R, -0.5 * h], [R, 0.5 * h]])
    inner = np.array([[R - t, -0.5 * h], [R - t, 0.5 * h]])
    parts += revolved_shell(outer, inner, wall_segments(R, shape.segments))
    if shape.handle_length > 0:
        x0, x1 = R - t, R + shape.handle_length
        parts.append(_box((x1 - x0, shape.handle_width, shape.handle_thickness),
                          (0.5 * (x0 + x1), 0.0, 0.5 * h - 0.5 * shape.handle_thickness)))
    return parts


def bowl_profile(shape: BowlShape, bands: int) -> tuple[F, F]:
    """Outer and inner ``(bands + 1, 2)`` profiles ``(r, z)`` of a bowl's curved wall, from
    the edge of the flat base to the rim."""
    return bowl_wall(shape.radius, shape.height, shape.base_radius(), shape.thickness, bands)


def bowl_wall(R: float, h: float, rb: float, t: float, bands: int) -> tuple[F, F]:
    """:func:`bowl_profile` from the numbers: rim radius ``R``, height ``h``, flat-base radius
    ``rb`` and shell thickness ``t`` (m), for code that varies them (a fit)."""
    s = np.linspace(0.0, 1.0, bands + 1) * 0.5 * math.pi
    a, b = R - rb, h
    outer = np.stack([rb + a * np.sin(s), -0.5 * h + b * (1.0 - np.cos(s))], axis=1)
    tangent = np.stack([a * np.cos(s), b * np.sin(s)], axis=1)
    normal_in = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    normal_in /= np.maximum(np.linalg.norm(normal_in, axis=1, keepdims=True), 1e-12)
    return outer, outer + t * normal_in


def bowl_bands(shape: BowlShape) -> int:
    """Bands along a bowl's profile: about one per 2 cm of profile length, 4 to 8."""
    a, b = shape.radius - shape.base_radius(), shape.height
    quarter = 0.25 * math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    return int(min(8, max(4, math.ceil(quarter / 0.02))))


def bowl_parts(shape: BowlShape) -> list[GeomPart]:
    """Flat base and curved shell cells of a bowl."""
    h = shape.height
    parts = [_disc(shape.base_radius(), -0.5 * h, -0.5 * h + shape.thickness)]
    outer, inner = bowl_profile(shape, bowl_bands(shape))
    return parts + revolved_shell(outer, inner, wall_segments(shape.radius, shape.segments))


def bucket_parts(shape: BucketShape) -> list[GeomPart]:
    """Bottom disc and sloped wall ring of a bucket (wall thickness measured across the wall)."""
    rt, rb, h, t = shape.radius_top, shape.radius_bottom, shape.height, shape.thickness
    across = t * math.hypot(h, rt - rb) / h  # horizontal wall width for a thickness t across the wall
    parts = [_disc(rb, -0.5 * h, -0.5 * h + t)]
    outer = np.array([[rb, -0.5 * h], [rt, 0.5 * h]])
    inner = outer - np.array([across, 0.0])
    parts += revolved_shell(outer, inner, wall_segments(max(rt, rb), shape.segments))
    return parts + (handle_parts(shape) if shape.handle is not None else [])


def handle_parts(shape: BucketShape) -> list[GeomPart]:
    """The three bars of a bucket's handle (:class:`~caster_core.scene.HandleSpec`); the level
    bars start inside the wall so that the handle is one piece with it."""
    handle = shape.handle
    assert handle is not None
    t, w, cz = handle.thickness, handle.width, handle.center_z
    top, bottom = cz + 0.5 * (handle.height - t), cz - 0.5 * (handle.height - t)
    outer_x = shape.radius_at(cz) + handle.reach
    parts = [_box((t, w, handle.height), (outer_x - 0.5 * t, 0.0, cz))]
    for z in (top, bottom):
        start = shape.radius_at(z) - shape.thickness
        parts.append(_box((outer_x - start, w, t), (0.5 * (outer_x + start), 0.0, z)))
    return parts


def box_container_parts(inner: tuple[float, float, float], t: float) -> list[GeomPart]:
    """Bottom slab and four walls around a box cavity of ``inner`` extents (m), walls ``t``."""
    ix, iy, iz = inner
    ox, oy, oz = ix + 2 * t, iy + 2 * t, iz + t
    bottom = -0.5 * oz
    wall_z = bottom + t + 0.5 * iz
    return [
        _box((ox, oy, t), (0.0, 0.0, bottom + 0.5 * t)),
        _box((t, oy, iz), (0.5 * (ix + t), 0.0, wall_z)),
        _box((t, oy, iz), (-0.5 * (ix + t), 0.0, wall_z)),
        _box((ix, t, iz), (0.0, 0.5 * (iy + t), wall_z)),
        _box((ix, t, iz), (0.0, -0.5 * (iy + t), wall_z)),
    ]


def basket_parts(shape: BasketShape) -> list[GeomPart]:
    """A basket: a box open at the top."""
    return box_container_parts(shape.inner_size, shape.wall_thickness)


def tray_parts(shape: TrayShape) -> list[GeomPart]:
    """A tray: a box open at the top, given by its outer size."""
    t = shape.thickness
    return box_container_parts((shape.size[0] - 2 * t, shape.size[1] - 2 * t, shape.height - t), t)


def toaster_slots(shape: ToasterShape) -> list[tuple[float, float]]:
    """The y-intervals ``(low, high)`` (m) of the toaster's slots."""
    width = shape.slot_size[1]
    across = shape.slots * width + (shape.slots - 1) * shape.slot_gap
    start = -0.5 * across
    return [(start + k * (width + shape.slot_gap), start + k * (width + shape.slot_gap) + width) for k in range(shape.slots)]


def toaster_parts(shape: ToasterShape) -> list[GeomPart]:
    """A block under the slots, end walls, and the walls beside and between the slots."""
    X, Y, Z = shape.size
    lx, _, depth = shape.slot_size
    top_z = 0.5 * Z - 0.5 * depth
    parts = [_box((X, Y, Z - depth), (0.0, 0.0, -0.5 * Z + 0.5 * (Z - depth)))]
    end = 0.5 * (X - lx)
    parts += [_box((end, Y, depth), (sign * 0.5 * (lx + end), 0.0, top_z)) for sign in (1.0, -1.0)]
    edges = [-0.5 * Y] + [y for slot in toaster_slots(shape) for y in slot] + [0.5 * Y]
    for low, high in zip(edges[0::2], edges[1::2]):
        parts.append(_box((lx, high - low, depth), (0.0, 0.5 * (low + high), top_z)))
    return parts


LOWERINGS = {
    "pan": pan_parts,
    "bowl": bowl_parts,
    "bucket": bucket_parts,
    "basket": basket_parts,
    "tray": tray_parts,
    "toaster": toaster_parts,
}


_LOWERED: dict[tuple[type, str], tuple[GeomPart, ...]] = {}
_LOWERED_MAX = 256


def container_parts(shape: PanShape | BowlShape | BucketShape | BasketShape | TrayShape | ToasterShape) -> tuple[GeomPart, ...]:
    """The convex parts of a parametric container, in its frame ``O``. Each distinct shape (by
    its fields) is lowered once; its parts, vertex arrays read-only, are shared by every call."""
    key = (type(shape), shape.model_dump_json())
    parts = _LOWERED.get(key)
    if parts is None:
        parts = tuple(LOWERINGS[shape.type](shape))
        for part in parts:
            if part.vertices is not None:
                part.vertices.setflags(write=False)
        if len(_LOWERED) >= _LOWERED_MAX:
            _LOWERED.clear()
        _LOWERED[key] = parts
    return parts
