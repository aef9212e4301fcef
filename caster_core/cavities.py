"""The hollow of a container, in its frame ``O``: what ``inside`` and ``poured_fraction``
judge against and where a particle group's lattice is filled.

A cavity is the space between the container's floor and its rim height whose horizontal
section at height ``z`` is either a disc of radius ``r(z)`` about the z axis (pan, bowl,
bucket) or a union of axis-aligned rectangles (basket, tray, toaster slots). The radii follow
the lowered walls of :mod:`caster_core.containers` (the apothem of the wall polygon, the
piecewise-linear inner profile of a bowl), so a point inside the cavity is outside every
convex part. A mesh object's cavity is its bounding box in ``O`` (floor at its bottom, rim at
its top): a coarse stand-in for meshes whose hollow is unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.scene import (
    BasketShape,
    BowlShape,
    BucketShape,
    MeshShape,
    ObjectSpec,
    PanShape,
    ToasterShape,
    TrayShape,
)

F = NDArray[np.float64]

#: Shape types with a cavity.
CAVITY_TYPES = ("pan", "bowl", "bucket", "basket", "tray", "toaster", "mesh")


@dataclass(frozen=True, eq=False)
class Cavity:
    """A container's hollow in its frame ``O`` (m).

    ``floor_z`` and ``rim_z`` bound it vertically. Round: ``profile_z`` ``(K,)`` increasing
    heights and ``profile_r`` ``(K,)`` the wall's inner radius there (linear in between,
    constant beyond the ends). Rectangular: ``rects`` ``(R, 4)`` rows ``[x_low, x_high,
    y_low, y_high]``.
    """

    floor_z: float
    rim_z: float
    profile_z: F | None = None
    profile_r: F | None = None
    rects: F | None = None

    @property
    def round(self) -> bool:
        return self.profile_z is not None

    def radius_at(self, z: F) -> F:
        """Inner wall radius (m) at heights ``z`` (any shape); round cavities only."""
        assert self.profile_z is not None and self.profile_r is not None
        return np.interp(z, self.profile_z, self.profile_r)

    def half_width_at(self, z: float) -> float:
        """The section's inner half width (m) at height ``z``: the wall's radius of a round
        cavity, half the narrowest side of a rectangular one's rectangles."""
        if self.round:
            return float(self.radius_at(np.array(z)))
        assert self.rects is not None
        return float(0.5 * np.min(self.rects[:, 1::2] - self.rects[:, ::2]))

    def horizontal_excess(self, p_O: F, clearance: float = 0.0) -> F:
        """How far (m) points ``(..., 3)`` lie outside the cavity's section at their height,
        shrunk by ``clearance``; negative = inside by that much."""
        p = np.asarray(p_O, float)
        x, y = p[..., 0], p[..., 1]
        if self.round:
            return np.hypot(x, y) - (self.radius_at(p[..., 2]) - clearance)
        assert self.rects is not None
        r = self.rects
        dx = np.maximum(r[:, 0] - x[..., None], x[..., None] - r[:, 1])
        dy = np.maximum(r[:, 2] - y[..., None], y[..., None] - r[:, 3])
        return np.min(np.maximum(dx, dy), axis=-1) + clearance

    def excess(self, p_O: F, above_rim_m: float = 0.0) -> tuple[F, F, F]:
        """For points ``(..., 3)`` in ``O``: how far (m) each lies outside the wall, above the
        rim (plus ``above_rim_m``) and below the floor; a value <= 0 means that test passes."""
        p = np.asarray(p_O, float)
        z = p[..., 2]
        return self.horizontal_excess(p), z - (self.rim_z + above_rim_m), self.floor_z - z

    def contains(self, p_O: F, above_rim_m: float = 0.0) -> NDArray[np.bool_]:
        """Which points ``(..., 3)`` in ``O`` lie in the cavity (boundary included)."""
        wall, rim, floor = self.excess(p_O, above_rim_m)
        return (wall <= 1e-9) & (rim <= 1e-9) & (floor <= 1e-9)


def _apothem(radius: float, requested: int | None) -> float:
    from caster_core.containers import wall_segments

    return radius * math.cos(math.pi / wall_segments(radius, requested))


def _box_rects(half_x: float, half_y: float) -> F:
    return np.array([[-half_x, half_x, -half_y, half_y]], float)


def container_cavity(obj: ObjectSpec, base_dir: Path | None = None) -> Cavity:
    """The cavity of ``obj`` in its frame ``O``; :class:`ValueError` for shapes without one
    (primitives: use ``on_top`` for those)."""
    shape = obj.shape
    if isinstance(shape, PanShape):
        h = shape.wall_height
        r = _apothem(shape.radius, shape.segments) - shape.wall_thickness
        return Cavity(-0.5 * h + shape.bottom_thickness, 0.5 * h, np.array([-0.5 * h, 0.5 * h]), np.array([r, r]))
    if isinstance(shape, BowlShape):
        from caster_core.containers import bowl_bands, bowl_profile, wall_segments

        _, inner = bowl_profile(shape, bowl_bands(shape))
        shrink = math.cos(math.pi / wall_segments(shape.radius, shape.segments))
        return Cavity(-0.5 * shape.height + shape.thickness, 0.5 * shape.height,
                      np.asarray(inner[:, 1], float), np.asarray(inner[:, 0], float) * shrink)
    if isinstance(shape, BucketShape):
        from caster_core.containers import wall_segments

        h, t = shape.height, shape.thickness
        across = t * math.hypot(h, shape.radius_top - shape.radius_bottom) / h
        shrink = math.cos(math.pi / wall_segments(max(shape.radius_top, shape.radius_bottom), shape.segments))
        radii = np.array([shape.radius_bottom - across, shape.radius_top - across]) * shrink
        return Cavity(-0.5 * h + t, 0.5 * h, np.array([-0.5 * h, 0.5 * h]), radii)
    if isinstance(shape, BasketShape):
        ix, iy, iz = shape.inner_size
        t = shape.wall_thickness
        outer_z = iz + t
        return Cavity(-0.5 * outer_z + t, 0.5 * outer_z, rects=_box_rects(0.5 * ix, 0.5 * iy))
    if isinstance(shape, TrayShape):
        t = shape.thickness
        return Cavity(-0.5 * shape.height + t, 0.5 * shape.height,
                      rects=_box_rects(0.5 * shape.size[0] - t, 0.5 * shape.size[1] - t))
    if isinstance(shape, ToasterShape):
        from caster_core.containers import toaster_slots

        Z = shape.size[2]
        half_x = 0.5 * shape.slot_size[0]
        rects = np.array([[-half_x, half_x, low, high] for low, high in toaster_slots(shape)], float)
        return Cavity(0.5 * Z - shape.slot_size[2], 0.5 * Z, rects=rects)
    if isinstance(shape, MeshShape):
        from caster_core.shapes import object_aabb

        lower, upper = object_aabb(obj, np.eye(4), base_dir)
        rects = np.array([[lower[0], upper[0], lower[1], upper[1]]], float)
        return Cavity(float(lower[2]), float(upper[2]), rects=rects)
    raise ValueError(
        f"object '{obj.name}' is a {shape.type}, which has no cavity; containers are {', '.join(CAVITY_TYPES)}"
    )


def lattice_in_cavity(cavity: Cavity, radius: float, count: int, gap: float) -> F:
    """The first ``count`` centres ``(count, 3)`` in ``O`` of a square lattice of spheres of
    ``radius`` (m), ``2 radius + gap`` apart, that fit in ``cavity`` with ``gap`` to the floor
    and walls and their tops at most at the rim; filled layer by layer from the floor, each
    layer in order of y then x. Fewer rows when fewer fit."""
    pitch = 2.0 * radius + gap
    clearance = radius + gap
    z_low, z_high = cavity.floor_z + clearance, cavity.rim_z - radius
    if z_high < z_low - 1e-12:
        return np.zeros((0, 3))
    zs = z_low + pitch * np.arange(int(math.floor((z_high - z_low) / pitch + 1e-9)) + 1)
    if cavity.round:
        extent = float(np.max(cavity.profile_r))
        boxes = [(-extent, extent, -extent, extent)]
    else:
        assert cavity.rects is not None
        boxes = [tuple(float(v) for v in rect) for rect in cavity.rects]

    def axis(low: float, high: float) -> F:
        n = int(math.floor(max(0.0, high - low - 2.0 * clearance) / pitch + 1e-9)) + 1
        return 0.5 * (low + high) + pitch * (np.arange(n) - 0.5 * (n - 1))

    grids = []
    for x_low, x_high, y_low, y_high in boxes:  # each rectangle its own grid, centred in it
        Y, X = np.meshgrid(axis(y_low, y_high), axis(x_low, x_high), indexing="ij")
        grids.append(np.stack([X.ravel(), Y.ravel()], axis=1))
    grid = np.concatenate(grids)
    out: list[F] = []
    for z in zs:
        layer = np.concatenate([grid, np.full((len(grid), 1), z)], axis=1)
        fits = np.ones(len(layer), bool)
        for dz in (-radius, 0.0, radius):  # a round wall's radius changes over the sphere's height
            probe = layer + np.array([0.0, 0.0, dz])
            fits &= cavity.horizontal_excess(probe, clearance) <= 1e-12
        out.append(layer[fits])
        if sum(len(o) for o in out) >= count:
            break
    points = np.concatenate(out) if out else np.zeros((0, 3))
    return points[:count]
