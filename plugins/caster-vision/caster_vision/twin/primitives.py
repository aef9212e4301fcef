"""TwinBuilder ``primitives``: a twin scene from one RGB-D picture and one mask per object.

The method (docs/twin-builders/primitives.md has the measured accuracy):

1. **Table.** The table top is the largest nearly horizontal plane in the picture's depth
   (:func:`caster_core.pointclouds.table_plane`, seeded RANSAC), fitted with every masked pixel
   left out. Its height is the scene's table height; its top is the axis-aligned rectangle
   around its inlier points and every built object (clipped to a size range). Object points
   are then expressed in the *table frame* ``T`` (z = height above the fitted plane), so a
   slightly tilted camera calibration does not tilt the objects.
2. **Points.** Per non-empty mask: the mask eroded by ``erode_px`` (mixed edge pixels go),
   its pixels with depth, points far outside their percentile range dropped. The top is a
   high percentile of the heights; the bottom is the table, or (``stacking``) the surface the
   camera sees right below the object's lowest visible points, where that lies above the
   table (a block on a board; a flat-bottomed shape overhanging a board's edge keeps the
   height of its lowest visible points).
3. **Shapes.** Each candidate is initialised from the points (minimum-area rectangle of the
   footprint, circle fits, RANSAC circle on a container's rim) and refined by robust
   Levenberg-Marquardt on the points' distances to its surface, with the bottom held on the
   support. The unseen back is completed by the shape's symmetry: an upright primitive's top
   is seen whole from above, so its footprint comes from the top and the sides together; a
   circle is fitted to the visible arc and top; a sphere's or lying capsule's centre follows
   from the visible cap; a container's outer front wall and inner back wall place its axis,
   radius and wall; a box side hidden behind something nearer grows while the camera would
   not have seen past the grown part (free-space check). Containers are tried only where the
   points show a cavity: points over the back and the middle of the footprint markedly lower
   than the rim. A candidate's misfit is its robust residual plus a penalty for the share of
   its volume the camera sees past (a box's corners round a disc, a solid over a cavity);
   the smallest misfit wins, scaled up by ``preference_step`` per step down the solids of
   ``candidates`` (simplest first). When even the best misses ``mesh_residual_m`` and
   ``mesh_dir`` is set, the object becomes the convex hull of its points' footprint extruded
   down to its support (an STL file).
4. **Physics and looks.** Upright (or lying, for a capsule) on its support, yaw as fitted;
   mass = ``density_kg_m3`` x the filled volume (solids) or the wall volume (containers),
   clipped to ``mass_range_kg``; friction ``friction``; colour the mean of the mask's pixels.

Everything is deterministic: the RANSAC fits are seeded by ``seed`` and the rest is plain
arithmetic on the picture.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from caster_core.camera import project
from caster_core.containers import bowl_wall
from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_pose, matrix_to_quat
from caster_core.pointclouds import Plane, pixel_points_W, table_plane
from caster_core.scene import (
    BasketShape,
    BowlShape,
    BoxShape,
    BucketShape,
    CameraSpec,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    IntrinsicsSpec,
    MeshShape,
    ObjectSpec,
    PanShape,
    RobotSpec,
    SceneSpec,
    SphereShape,
    TableSpec,
    TrayShape,
)
from caster_core.shapes import mass_properties, object_aabb, part_aabb, parts_contain, shape_parts
from caster_core.types import Observation
from caster_vision.specs import PrimitivesConfig

F = NDArray[np.float64]
B = NDArray[np.bool_]

__all__ = ["FitReport", "PrimitivesTwinBuilder", "TableFrame"]

_SOLIDS = ("box", "cylinder", "sphere", "capsule", "ellipsoid")
_CONTAINER_POINTS = 800  # container fits (distances to a cross-section outline) use at most this many points
_MIN_CAVITY_M = 0.02  # a container's cavity is at least this wide (m)
_HUBER_M = 0.003  # robust loss knee of the shape refinements (m): about 2-3 x the depth noise at 1 m


# --- frames -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TableFrame:
    """The table frame ``T``: origin on the fitted plane (below the table inliers' centroid),
    z along the plane's normal (up), x along ``W``'s x projected onto the plane."""

    R_WT: F
    origin_W: F

    @classmethod
    def from_plane(cls, plane: Plane, inliers_W: F) -> TableFrame:
        n = np.asarray(plane.normal, float)
        x = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if np.linalg.norm(x) < 1e-6:  # cannot happen for a table tilted less than 90 deg
            x = np.array([0.0, 1.0, 0.0]) - n[1] * n
        x /= np.linalg.norm(x)
        R_WT = np.stack([x, np.cross(n, x), n], axis=1)
        centroid = np.asarray(inliers_W, float).reshape(-1, 3).mean(axis=0)
        return cls(R_WT=R_WT, origin_W=centroid - float(plane.height(centroid)) * n)

    def to_T(self, points_W: F) -> F:
        return (np.asarray(points_W, float) - self.origin_W) @ self.R_WT

    def to_W(self, points_T: F) -> F:
        return np.asarray(points_T, float) @ self.R_WT.T + self.origin_W

    @property
    def yaw_W_rad(self) -> float:
        """Yaw in ``W`` of ``T``'s x axis."""
        return math.atan2(self.R_WT[1, 0], self.R_WT[0, 0])


def _rot_z(yaw: float) -> F:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_LYING = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # object z along the yawed x: +90 deg about y


# --- what one object shows ----------------------------------------------------------------------


@dataclass
class _Picture:
    observation: Observation
    points_T: F  # (H, W, 3), NaN without depth
    valid: B  # (H, W) pixels with depth
    frame: TableFrame
    camera_T: F  # (3,) camera centre in T


@dataclass
class _View:
    name: str
    points: F  # (N, 3) in T, cleaned
    mask: B  # the full mask
    support_m: float  # bottom of a flat-bottomed shape (box, cylinder, bucket, pan, basket, tray) above the table
    round_support_m: float  # bottom of a round-bottomed one (sphere, capsule, ellipsoid, bowl)
    top_m: float
    rgb: tuple[float, float, float]

    @property
    def height_m(self) -> float:
        return max(self.top_m - self.support_m, 0.003)

    @property
    def round_height_m(self) -> float:
        return max(self.top_m - self.round_support_m, 0.003)


@dataclass(frozen=True)
class FitReport:
    """How one object was built: the chosen shape type, each tried candidate's robust residual
    (m) and seen-through share (of its volume where the camera sees past it), the points
    used, the support height and the cavity share (see the config)."""

    kind: str
    residuals_m: dict[str, float]
    points: int
    support_m: float
    cavity_share: float
    notes: tuple[str, ...] = ()
    seen_through: dict[str, float] = field(default_factory=dict)


@dataclass
class _Fit:
    kind: str
    shape: Any
    centre_T: F  # object origin in T
    yaw: float  # about T's z
    lying: bool
    residual_m: float
    params: F = field(default_factory=lambda: np.zeros(0))


# --- distances to surfaces (points in the object's local frame, z up) -----------------------------


def _local(points: F, centre: F, yaw: float) -> F:
    d = points - centre
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)


def _box_sdf(q: F, half: F) -> F:
    d = np.abs(q) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


def _polyline_distance(rz: F, path: F) -> F:
    """Distance of points ``(N, 2)`` to the segments of a path ``(K, 2)``."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(((rz[:, None, :] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    return np.linalg.norm(rz[:, None, :] - (a + t[..., None] * ab), axis=-1).min(axis=1)


def _bucket_path(rt: float, rb: float, h: float, t: float) -> F:
    across = t * math.hypot(h, rt - rb) / h
    return np.array([[0.0, -0.5 * h], [rb, -0.5 * h], [rt, 0.5 * h], [rt - across, 0.5 * h],
                     [rb - across + (rt - rb) * t / h, -0.5 * h + t], [0.0, -0.5 * h + t]])


def _bowl_path(R: float, h: float, frac: float, t: float, bands: int = 8) -> F:
    """The bowl's cross-section outline in (r, z) (caster_core.containers.bowl_wall): flat base,
    quarter-ellipse wall to a vertical rim, shell of thickness t."""
    outer, inner = bowl_wall(R, h, frac * R, t, bands)
    return np.vstack([[[0.0, -0.5 * h]], outer, inner[::-1], [[0.0, inner[0, 1]]]])


def _open_box_sdf(q: F, X: float, Y: float, h: float, t: float) -> F:
    outer = _box_sdf(q, np.array([0.5 * X, 0.5 * Y, 0.5 * h]))
    big = 1.0
    inner_centre = np.array([0.0, 0.0, -0.5 * h + t + big])
    inner = _box_sdf(q - inner_centre, np.array([max(0.5 * X - t, 1e-4), max(0.5 * Y - t, 1e-4), big]))
    return np.maximum(outer, -inner)


def _ellipsoid_distance(q: F, radii: F) -> F:
    scaled = q / radii
    k = np.linalg.norm(scaled, axis=1)
    grad = np.linalg.norm(q / radii**2, axis=1)
    return (k - 1.0) * k / np.maximum(grad, 1e-9)


# --- small robust fits ----------------------------------------------------------------------------


def _refine(distance: Callable[[F], F], p0: F, steps: F, lower: F, upper: F, iterations: int = 25) -> F:
    """Levenberg-Marquardt on the Huber loss of ``distance(params)`` (numeric Jacobian)."""
    k = _HUBER_M

    def cost(p: F) -> tuple[float, F]:
        r = distance(p)
        a = np.abs(r)
        return float(np.where(a <= k, 0.5 * a * a, k * (a - 0.5 * k)).sum()), r

    p = np.clip(np.asarray(p0, float), lower, upper)
    c, r = cost(p)
    lam = 1e-2
    for _ in range(iterations):
        J = np.empty((len(r), len(p)))
        for j, h in enumerate(steps):
            e = np.zeros_like(p)
            e[j] = h
            J[:, j] = (distance(p + e) - r) / h
        w = np.where(np.abs(r) <= k, 1.0, k / np.maximum(np.abs(r), 1e-12))
        A = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        moved = False
        for _ in range(8):
            step = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
            q = np.clip(p + step, lower, upper)
            c2, r2 = cost(q)
            if c2 < c - 1e-15:
                moved = np.abs(q - p).max() > 1e-8
                p, c, r = q, c2, r2
                lam = max(lam / 3.0, 1e-7)
                break
            lam *= 10.0
        if not moved:
            break
    return p


def _kasa_circle(xy: F) -> tuple[float, float, float]:
    """Algebraic least-squares circle through points ``(N, 2)``."""
    A = np.column_stack([xy[:, 0], xy[:, 1], np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    (a0, a1, a2), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = 0.5 * a0, 0.5 * a1
    return float(cx), float(cy), float(math.sqrt(max(a2 + cx * cx + cy * cy, 1e-12)))


def _hull_circle(xy: F) -> tuple[float, float, float]:
    """Circle fitted to the footprint's convex hull, resampled evenly along its perimeter."""
    hull = cv2.convexHull(xy.astype(np.float32)).reshape(-1, 2).astype(float)
    if len(hull) < 3:
        c = xy.mean(axis=0)
        return float(c[0]), float(c[1]), float(max(np.linalg.norm(xy - c, axis=1).max(), 0.005))
    ring = np.vstack([hull, hull[:1]])
    lengths = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    samples = np.linspace(0.0, s[-1], 96, endpoint=False)
    pts = np.column_stack([np.interp(samples, s, ring[:, 0]), np.interp(samples, s, ring[:, 1])])
    return _kasa_circle(pts)


def _ransac_circle(xy: F, tolerance: float, iterations: int, rng: np.random.Generator,
                   radius_range: tuple[float, float]) -> tuple[float, float, float] | None:
    """The circle through 3 of the points with the most inliers, refitted to them."""
    if len(xy) < 6:
        return None
    picks = rng.integers(0, len(xy), size=(iterations, 3))
    best, best_count = None, -1
    for i, j, k in picks:
        a, b, c = xy[i], xy[j], xy[k]
        d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
        if abs(d) < 1e-12:
            continue
        ux = ((a @ a) * (b[1] - c[1]) + (b @ b) * (c[1] - a[1]) + (c @ c) * (a[1] - b[1])) / d
        uy = ((a @ a) * (c[0] - b[0]) + (b @ b) * (a[0] - c[0]) + (c @ c) * (b[0] - a[0])) / d
        r = math.hypot(a[0] - ux, a[1] - uy)
        if not radius_range[0] <= r <= radius_range[1]:
            continue
        count = int(np.count_nonzero(np.abs(np.hypot(xy[:, 0] - ux, xy[:, 1] - uy) - r) <= tolerance))
        if count > best_count:
            best, best_count = (ux, uy, r), count
    if best is None:
        return None
    inliers = np.abs(np.hypot(xy[:, 0] - best[0], xy[:, 1] - best[1]) - best[2]) <= tolerance
    return _kasa_circle(xy[inliers]) if inliers.sum() >= 3 else best


def _min_area_rect(xy: F) -> tuple[float, float, float, float, float]:
    """cv2.minAreaRect of the footprint: centre x, y, yaw in [-pi/4, pi/4), extents along the
    yawed x and y (m)."""
    (cx, cy), (w, h), angle = cv2.minAreaRect(xy.astype(np.float32))
    yaw = math.radians(angle)
    while yaw >= math.pi / 4:
        yaw -= math.pi / 2
        w, h = h, w
    while yaw < -math.pi / 4:
        yaw += math.pi / 2
        w, h = h, w
    return float(cx), float(cy), yaw, max(float(w), 0.004), max(float(h), 0.004)


def _wrap_quarter(yaw: float, X: float, Y: float) -> tuple[float, float, float]:
    """The same box with its yaw in [-pi/4, pi/4) (extents swapped on quarter turns)."""
    while yaw >= math.pi / 4:
        yaw, X, Y = yaw - math.pi / 2, Y, X
    while yaw < -math.pi / 4:
        yaw, X, Y = yaw + math.pi / 2, Y, X
    return yaw, X, Y


def _wrap_half(yaw: float) -> float:
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


# --- the builder ----------------------------------------------------------------------------------


class PrimitivesTwinBuilder:
    """Builds a :class:`SceneSpec` from an observation and one mask per object (see the module
    docstring for the method and :class:`caster_vision.specs.PrimitivesConfig` for the knobs)."""

    def __init__(self, config: PrimitivesConfig | None = None) -> None:
        self.config = config if config is not None else PrimitivesConfig()

    # -- the protocol --------------------------------------------------------------------------

    def build(self, observation: Observation, masks: Mapping[str, NDArray[np.bool_]]) -> SceneSpec:
        return self.build_with_report(observation, masks)[0]

    def build_with_report(self, observation: Observation,
                          masks: Mapping[str, NDArray[np.bool_]]) -> tuple[SceneSpec, dict[str, FitReport]]:
        """The scene and, per built object, how it was built."""
        cfg = self.config
        H, W = observation.rgb.shape[:2]
        checked: dict[str, B] = {}
        for name, mask in masks.items():
            array = np.asarray(mask)
            if array.shape != (H, W):
                raise BadInputError(
                    f"mask '{name}' has shape {array.shape}, the observation's picture is (H, W) = ({H}, {W})",
                    "give one (H, W) boolean mask per object, the size of the observation's picture",
                )
            if not str(name):
                raise BadInputError("a mask has an empty name", "name every mask after its object")
            checked[str(name)] = array.astype(bool)

        points_W = pixel_points_W(observation)
        objects_px = np.zeros((H, W), bool)
        for mask in checked.values():
            objects_px |= mask
        table_points = points_W.copy()
        table_points[objects_px] = np.nan
        if np.count_nonzero(np.isfinite(table_points).all(axis=-1)) < 100:
            raise BadInputError("fewer than 100 pixels with depth lie outside the masks: no table left to fit",
                                "the masks must leave some of the table in view, and the depth must be known there")
        plane, inliers = table_plane(table_points, cfg.plane_threshold_m, cfg.plane_iterations, cfg.seed,
                                     math.radians(cfg.plane_max_tilt_deg))
        frame = TableFrame.from_plane(plane, points_W[inliers])
        picture = _Picture(
            observation=observation, points_T=frame.to_T(points_W), valid=np.isfinite(points_W).all(axis=-1),
            frame=frame, camera_T=frame.to_T(observation.X_WC[:3, 3]),
        )
        table_height = float(frame.origin_W[2])

        objects: list[ObjectSpec] = []
        reports: dict[str, FitReport] = {}
        for index, (name, mask) in enumerate(checked.items()):
            if not mask.any():
                continue
            obj, report = self._build_object(picture, name, mask, table_height, index)
            objects.append(obj)
            reports[name] = report

        table = self._table(points_W[inliers], objects, table_height)
        intr = observation.intrinsics
        camera = CameraSpec(
            name="observation", width=W, height=H,
            pinhole=IntrinsicsSpec(fx=float(intr.fx), fy=float(intr.fy), cx=float(intr.cx), cy=float(intr.cy)),
            pose=tuple(float(v) for v in matrix_to_pose(observation.X_WC)),
        )
        return SceneSpec(robot=RobotSpec(), table=table, objects=tuple(objects), cameras=(camera,)), reports

    # -- the table -----------------------------------------------------------------------------

    def _table(self, inliers_W: F, objects: list[ObjectSpec], height: float) -> TableSpec:
        cfg = self.config
        xy = inliers_W[:, :2]
        low, high = np.percentile(xy, 0.5, axis=0), np.percentile(xy, 99.5, axis=0)
        for obj in objects:
            lo, hi = object_aabb(obj)
            low = np.minimum(low, lo[:2] - cfg.table_margin_m)
            high = np.maximum(high, hi[:2] + cfg.table_margin_m)
        centre = 0.5 * (low + high)
        size = np.clip(high - low, cfg.table_min_size_m, cfg.table_max_size_m)
        return TableSpec(size=(float(size[0]), float(size[1])), center=(float(centre[0]), float(centre[1])),
                         height=height, friction=cfg.table_friction)

    # -- one object ----------------------------------------------------------------------------

    def _view(self, picture: _Picture, name: str, mask: B) -> _View | None:
        cfg = self.config
        used = mask & picture.valid
        if cfg.erode_px > 0:
            kernel = np.ones((2 * cfg.erode_px + 1, 2 * cfg.erode_px + 1), np.uint8)
            eroded = cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
            if np.count_nonzero(eroded & picture.valid) >= cfg.min_points:
                used = eroded & picture.valid
        if np.count_nonzero(used) < 3:
            return None
        colour_px = used if used.any() else mask
        rgb = picture.observation.rgb[colour_px].mean(axis=0) / 255.0
        points = picture.points_T[used]
        keep = points[:, 2] > -0.01  # nothing of an object on the table lies below it
        if keep.sum() >= 3:
            points = points[keep]
        low, high = np.percentile(points, 2.0, axis=0), np.percentile(points, 98.0, axis=0)
        margin = cfg.outlier_margin * (high - low) + 0.01
        keep = ((points >= low - margin) & (points <= high + margin)).all(axis=1)
        if keep.sum() >= 3:
            points = points[keep]
        flat, round_ = self._support(picture, mask) if cfg.stacking else (0.0, 0.0)
        top = max(float(np.percentile(points[:, 2], cfg.top_percentile)), 0.003)
        flat, round_ = (max(min(v, top - 0.003), 0.0) if v > 0 else 0.0 for v in (flat, round_))
        return _View(name=name, points=points, mask=mask, support_m=flat, round_support_m=round_, top_m=top,
                     rgb=(float(rgb[0]), float(rgb[1]), float(rgb[2])))

    def _support(self, picture: _Picture, mask: B) -> tuple[float, float]:
        """Heights of the object's bottom (0 = on the table), from the columns of the picture
        where the camera sees past the object's lowest visible pixel, onto a surface right
        there (within 3 cm) that does not rise above it (an occluder in front does).

        Returns the bottom of a flat-bottomed shape, whose lowest visible points are its
        bottom edge (the median over the columns of the surface's height where the lowest
        point is within 6 mm of it, a box resting on a board, else of the lowest point's,
        a box overhanging the board's edge), and of a round-bottomed one, which rests on the
        surface seen below it (the median height of that surface); each 0 when below
        ``support_min_m`` or when fewer than 30 % of the object's columns see past it."""
        H = mask.shape[0]
        gap = self.config.erode_px + 2
        lowest, below_h = [], []
        columns = np.flatnonzero(mask.any(axis=0))
        for col in columns:
            rows = np.flatnonzero(mask[:, col] & picture.valid[:, col])
            if not len(rows):
                continue
            row = int(rows.max())
            # the first pixel with depth below it, outside the mask (depth holes and edge dropout skipped)
            below = next((r for r in range(row + gap, min(row + gap + 8, H)) if not mask[r, col] and picture.valid[r, col]), None)
            if below is None:
                continue
            p_obj, p_below = picture.points_T[row, col], picture.points_T[below, col]
            if p_below[2] <= p_obj[2] + 0.01 and math.hypot(*(p_below[:2] - p_obj[:2])) <= 0.03:
                # resting on the surface below (within a few pixels' height of it) or above it
                lowest.append(p_below[2] if p_obj[2] - p_below[2] < 0.006 else p_obj[2])
                below_h.append(p_below[2])
        if len(lowest) < max(3, 0.3 * len(columns)):
            return 0.0, 0.0
        minimum = self.config.support_min_m
        flat, round_ = float(np.median(lowest)), float(np.median(below_h))
        return (flat if flat >= minimum else 0.0), (round_ if round_ >= minimum else 0.0)

    def _build_object(self, picture: _Picture, name: str, mask: B, table_height: float,
                      index: int) -> tuple[ObjectSpec, FitReport]:
        cfg = self.config
        view = self._view(picture, name, mask)
        notes: list[str] = []
        if view is None:
            fit = self._footprint_box(picture, name, mask)
            notes.append("too few pixels with depth: a thin box on the mask's footprint on the table")
            rgb = picture.observation.rgb[mask].mean(axis=0) / 255.0
            colour = (float(rgb[0]), float(rgb[1]), float(rgb[2]))
            report = FitReport(kind="box", residuals_m={}, points=0, support_m=0.0, cavity_share=0.0, notes=tuple(notes))
        else:
            fits, share = self._fits(picture, view, index)
            seen_through = {f.kind: self._seen_through(picture, view, f) for f in fits}

            def score(f: _Fit) -> float:
                misfit = f.residual_m + cfg.free_space_weight_m * seen_through[f.kind] + cfg.residual_floor_m
                return misfit * (1.0 + cfg.preference_step * self._rank(f.kind))

            best = min(fits, key=score)
            if best.kind in ("box", "basket", "tray"):
                best = self._restore_eroded_sides(picture, view, best)
            if best.kind == "box":
                best = self._complete_box(picture, view, best)
            if best.residual_m > cfg.mesh_residual_m:
                if cfg.mesh_dir is not None:
                    best = self._mesh(view, best.residual_m)
                    notes.append(f"no shape within {cfg.mesh_residual_m} m: convex hull mesh")
                else:
                    notes.append(f"no shape within {cfg.mesh_residual_m} m (no mesh_dir: kept the best shape)")
            colour = view.rgb
            report = FitReport(kind=best.kind, residuals_m={f.kind: f.residual_m for f in fits}, points=len(view.points),
                               support_m=view.support_m, cavity_share=share, notes=tuple(notes), seen_through=seen_through)
            fit = best
        frame = picture.frame
        on_plane = fit.centre_T * np.array([1.0, 1.0, 0.0])
        xy_W = frame.to_W(on_plane)[:2]
        yaw_W = fit.yaw + frame.yaw_W_rad
        R_WO = _rot_z(yaw_W) @ (_LYING if fit.lying else np.eye(3))
        q = matrix_to_quat(R_WO)
        pose = (float(xy_W[0]), float(xy_W[1]), float(table_height + fit.centre_T[2]), *(float(c) for c in q))
        volume = mass_properties(shape_parts(fit.shape))[0]
        low, high = cfg.mass_range_kg
        mass = float(np.clip(cfg.density_kg_m3 * volume, low, high))
        obj = ObjectSpec(name=name, shape=fit.shape, pose=pose, mass_kg=mass, friction=cfg.friction,
                         rgba=(*(float(np.clip(c, 0.0, 1.0)) for c in colour), 1.0))
        return obj, report

    # -- candidates ----------------------------------------------------------------------------

    def _rank(self, kind: str) -> int:
        """Preference rank of a shape type: its place among the allowed solids; 1 for every
        container (they are tried only where a cavity shows, and none is simpler than
        another)."""
        if kind not in _SOLIDS:
            return 1
        solids = [k for k in dict.fromkeys(self.config.candidates) if k in _SOLIDS]
        return solids.index(kind) if kind in solids else 0

    def _fits(self, picture: _Picture, view: _View, index: int) -> tuple[list[_Fit], float]:
        cfg = self.config
        pts = view.points
        if len(pts) > cfg.fit_points:
            pts = pts[np.linspace(0, len(pts) - 1, cfg.fit_points).astype(int)]
        s, Hh = view.support_m, view.height_m
        cx, cy, yaw, X, Y = _min_area_rect(pts[:, :2])
        wanted = set(cfg.candidates)
        fits: list[_Fit] = []
        cap = cfg.residual_cap_m
        span = max(X, Y)
        reach = 0.5 * span + 0.02  # a fitted centre stays this close to the footprint's centre (m)
        c_lo, c_hi = [cx - reach, cy - reach], [cx + reach, cy + reach]
        size_hi = 1.5 * span + 0.02  # and no horizontal size grows beyond this (m)
        if len(pts) < cfg.min_fit_points:  # too few points to tell shapes apart: a box on their footprint
            return [_Fit("box", BoxShape(type="box", size=(X, Y, Hh)), np.array([cx, cy, s + 0.5 * Hh]), yaw, False, 0.0)], 0.0

        def score(distances: F) -> float:
            """Robust mean distance (m), the points in the top fifth of the object's height
            and the rest weighing the same (a flat object's few side points decide its
            outline). ``distances`` are of ``pts`` or of an even subsample of them."""
            heights = pts[np.linspace(0, len(pts) - 1, len(distances)).astype(int), 2] if len(distances) != len(pts) else pts[:, 2]
            top_band = heights >= view.top_m - 0.2 * view.height_m
            a = np.minimum(np.abs(distances), cap)
            if min(top_band.sum(), (~top_band).sum()) >= 10:
                return float(0.5 * (a[top_band].mean() + a[~top_band].mean()))
            return float(a.mean())

        # box: (cx, cy, yaw, X, Y, H)
        if "box" in wanted:
            def box_d(p: F) -> F:
                q = _local(pts, np.array([p[0], p[1], s + 0.5 * p[5]]), p[2])
                return _box_sdf(q, 0.5 * p[3:6])

            p = _refine(box_d, np.array([cx, cy, yaw, X, Y, Hh]), np.array([1e-4, 1e-4, 1e-3, 1e-4, 1e-4, 1e-4]),
                        np.array([*c_lo, -np.inf, 0.004, 0.004, 0.003]), np.array([*c_hi, np.inf, size_hi, size_hi, 2.0]))
            byaw, bX, bY = _wrap_quarter(float(p[2]), float(p[3]), float(p[4]))
            fits.append(_Fit("box", BoxShape(type="box", size=(bX, bY, float(p[5]))),
                             np.array([p[0], p[1], s + 0.5 * p[5]]), byaw, False, score(box_d(p)), p))

        # upright cylinder: (cx, cy, R, H)
        if "cylinder" in wanted:
            hx, hy, hr = _hull_circle(pts[:, :2])

            def cyl_d(p: F) -> F:
                q = pts - np.array([p[0], p[1], s + 0.5 * p[3]])
                rz = np.column_stack([np.hypot(q[:, 0], q[:, 1]), q[:, 2]])
                return _box_sdf(rz, np.array([p[2], 0.5 * p[3]]))

            p = _refine(cyl_d, np.array([hx, hy, hr, Hh]), np.full(4, 1e-4),
                        np.array([*c_lo, 0.003, 0.003]), np.array([*c_hi, 0.5 * size_hi, 2.0]))
            fits.append(_Fit("cylinder", CylinderShape(type="cylinder", radius=float(p[2]), height=float(p[3])),
                             np.array([p[0], p[1], s + 0.5 * p[3]]), 0.0, False, score(cyl_d(p)), p))

        # round-bottomed shapes rest on the surface seen below them
        sr, Hr = view.round_support_m, view.round_height_m

        # sphere resting on the support: (cx, cy, R)
        if "sphere" in wanted:
            towards = picture.camera_T[:2] - np.array([cx, cy])
            towards /= max(np.linalg.norm(towards), 1e-9)
            c0 = np.array([cx, cy]) - 0.3 * (0.5 * Hr) * towards

            def sph_d(p: F) -> F:
                return np.linalg.norm(pts - np.array([p[0], p[1], sr + p[2]]), axis=1) - p[2]

            p = _refine(sph_d, np.array([c0[0], c0[1], 0.5 * Hr]), np.full(3, 1e-4),
                        np.array([*c_lo, 0.003]), np.array([*c_hi, 0.5 * size_hi]))
            fits.append(_Fit("sphere", SphereShape(type="sphere", radius=float(p[2])),
                             np.array([p[0], p[1], sr + p[2]]), 0.0, False, score(sph_d(p)), p))

        # capsule lying along its long horizontal axis: (cx, cy, yaw, half length, r)
        long_axis, length = (yaw, X) if X >= Y else (yaw + 0.5 * math.pi, Y)
        if "capsule" in wanted and length > 2.4 * (0.5 * Hr):
            def cap_d(p: F) -> F:
                q = _local(pts, np.array([p[0], p[1], sr + p[4]]), p[2])
                along = np.clip(q[:, 0], -p[3], p[3])
                return np.linalg.norm(q - np.column_stack([along, np.zeros(len(q)), np.zeros(len(q))]), axis=1) - p[4]

            r0 = 0.5 * Hr
            p = _refine(cap_d, np.array([cx, cy, long_axis, max(0.5 * length - r0, 0.002), r0]), np.array([1e-4, 1e-4, 1e-3, 1e-4, 1e-4]),
                        np.array([*c_lo, -np.inf, 0.001, 0.003]), np.array([*c_hi, np.inf, 0.5 * size_hi, 0.5 * size_hi]))
            fits.append(_Fit("capsule", CapsuleShape(type="capsule", radius=float(p[4]), length=float(2 * p[3])),
                             np.array([p[0], p[1], sr + p[4]]), _wrap_half(float(p[2])), True, score(cap_d(p)), p))

        # ellipsoid resting on the support: (cx, cy, yaw, a, b, c)
        if "ellipsoid" in wanted:
            def ell_d(p: F) -> F:
                q = _local(pts, np.array([p[0], p[1], sr + p[5]]), p[2])
                return _ellipsoid_distance(q, p[3:6])

            p = _refine(ell_d, np.array([cx, cy, yaw, 0.5 * X, 0.5 * Y, 0.5 * Hr]), np.array([1e-4, 1e-4, 1e-3, 1e-4, 1e-4, 1e-4]),
                        np.array([*c_lo, -np.inf, 0.003, 0.003, 0.003]), np.array([*c_hi, np.inf, 0.5 * size_hi, 0.5 * size_hi, 1.0]))
            eyaw, ea, eb = _wrap_quarter(float(p[2]), float(p[3]), float(p[4]))
            fits.append(_Fit("ellipsoid", EllipsoidShape(type="ellipsoid", radii=(ea, eb, float(p[5]))),
                             np.array([p[0], p[1], sr + p[5]]), eyaw, False, score(ell_d(p)), p))

        share = self._cavity_share(picture, view, pts, cx, cy, X, Y)
        roomy = min(X, Y) >= _MIN_CAVITY_M + 2 * cfg.wall_thickness_m  # a cavity needs room: a standing plate has none
        if share >= cfg.cavity_min_share and roomy and Hh >= 2 * cfg.wall_thickness_m + 0.004:
            fits += self._container_fits(picture, view, pts, (cx, cy, yaw, X, Y), index, score, (c_lo, c_hi, size_hi))
        if not fits:  # only containers were allowed and none fits: a box on the footprint
            fits.append(_Fit("box", BoxShape(type="box", size=(X, Y, Hh)), np.array([cx, cy, s + 0.5 * Hh]),
                             yaw, False, float("inf")))
        return fits, share

    def _cavity_share(self, picture: _Picture, view: _View, pts: F, cx: float, cy: float, X: float, Y: float) -> float:
        """Share of the points over the back part and the middle of the footprint that lie
        markedly lower than the top: a solid's top covers those, a container shows its inside."""
        cfg = self.config
        centre = np.array([cx, cy])
        towards = picture.camera_T[:2] - centre
        towards /= max(np.linalg.norm(towards), 1e-9)
        radius = 0.5 * min(X, Y)
        rel = pts[:, :2] - centre
        region = (rel @ towards < -0.2 * radius) | (np.linalg.norm(rel, axis=1) < 0.5 * radius)
        if region.sum() < 10:
            return 0.0
        depth = max(cfg.cavity_min_depth_m, cfg.cavity_depth_fraction * min(view.height_m, radius))
        return float(np.mean(pts[region, 2] < view.top_m - depth))

    def _container_fits(self, picture: _Picture, view: _View, pts: F, rect: tuple[float, float, float, float, float],
                        index: int, score: Callable[[F], float],
                        bounds: tuple[list[float], list[float], float]) -> list[_Fit]:
        cfg = self.config
        wanted = set(cfg.candidates)
        s, Hh, t = view.support_m, view.height_m, cfg.wall_thickness_m
        if len(pts) > _CONTAINER_POINTS:
            pts = pts[np.linspace(0, len(pts) - 1, _CONTAINER_POINTS).astype(int)]
        fits: list[_Fit] = []
        rng = np.random.default_rng([cfg.seed, index])
        upper = pts[pts[:, 2] > s + 0.6 * Hh]
        circle = _ransac_circle(upper[:, :2], 0.004, 200, rng, (max(2.5 * t, 0.01), 0.5)) if len(upper) >= 6 else None
        if circle is None:
            circle = _hull_circle(pts[:, :2])
        c_lo, c_hi, size_hi = bounds
        r_hi = max(0.5 * size_hi, 3 * t)
        ccx, ccy, R = circle
        R = float(np.clip(R, 2.5 * t, r_hi))
        ccx, ccy = float(np.clip(ccx, c_lo[0], c_hi[0])), float(np.clip(ccy, c_lo[1], c_hi[1]))

        # the rim is the top of the points: containers keep the height Hh (a free height
        # would slide up along a vertical wall)
        zc = s + 0.5 * Hh
        # the wall thickness is fitted too: the outer front wall and the inner back wall both show
        t_lo, t_hi = 0.5 * t, max(4.0 * t, 0.02)

        def radial(p: F, centre_z: float = zc) -> F:
            q = pts - np.array([p[0], p[1], centre_z])
            return np.column_stack([np.hypot(q[:, 0], q[:, 1]), q[:, 2]])

        if "bucket" in wanted:
            def bucket_d(p: F) -> F:
                return _polyline_distance(radial(p), _bucket_path(p[2], p[3], Hh, p[4]))

            p = _refine(bucket_d, self._round_start(bucket_d, picture, ccx, ccy, R, t, lambda c, r, th: [*c, r, r, th]), np.full(5, 1e-4),
                        np.array([*c_lo, 2.5 * t, 2.5 * t, t_lo]), np.array([*c_hi, r_hi, r_hi, t_hi]))
            try:
                shape = BucketShape(type="bucket", radius_top=float(p[2]), radius_bottom=float(p[3]), height=float(Hh),
                                    thickness=float(min(p[4], 0.9 * min(p[2], p[3]), 0.9 * Hh)))
                fits.append(_Fit("bucket", shape, np.array([p[0], p[1], zc]), 0.0, False, score(bucket_d(p)), p))
            except ValidationError:
                pass

        if "bowl" in wanted:  # round-bottomed: it rests on the surface seen below it
            Hb = view.round_height_m
            zb = view.round_support_m + 0.5 * Hb

            def bowl_t(R_: float, frac: float, thickness: float) -> float:
                a, b = R_ - frac * R_, Hb
                return min(thickness, 0.45 * min(a * a / b, b * b / a), 0.45 * Hb)

            def bowl_d(p: F) -> F:
                return _polyline_distance(radial(p, zb), _bowl_path(p[2], Hb, p[3], bowl_t(p[2], p[3], p[4])))

            p = _refine(bowl_d, self._round_start(bowl_d, picture, ccx, ccy, R, t, lambda c, r, th: [*c, r, 0.5, th]), np.full(5, 1e-4),
                        np.array([*c_lo, 2.5 * t, 0.2, t_lo]), np.array([*c_hi, r_hi, 0.7, t_hi]))
            try:
                shape = BowlShape(type="bowl", radius=float(p[2]), height=float(Hb), thickness=float(bowl_t(p[2], p[3], p[4])),
                                  bottom_radius=float(p[3] * p[2]))
                fits.append(_Fit("bowl", shape, np.array([p[0], p[1], zb]), 0.0, False, score(bowl_d(p)), p))
            except ValidationError:
                pass

        if "pan" in wanted:
            handle = self._handle(pts, view, ccx, ccy, R)
            if handle is not None:
                yaw, length, width = handle
                thickness = min(0.012, 0.8 * Hh)

                def pan_d(p: F) -> F:
                    wall = _polyline_distance(radial(p), _bucket_path(p[2], p[2], Hh, t))
                    x0, x1 = p[2] - t, p[2] + length
                    middle = 0.5 * (x0 + x1)
                    hq = _local(pts, np.array([p[0] + middle * math.cos(yaw), p[1] + middle * math.sin(yaw),
                                               zc + 0.5 * Hh - 0.5 * thickness]), yaw)
                    return np.minimum(wall, np.abs(_box_sdf(hq, np.array([0.5 * (x1 - x0), 0.5 * width, 0.5 * thickness]))))

                p = _refine(pan_d, np.array([ccx, ccy, R]), np.full(3, 1e-4), np.array([*c_lo, 2.5 * t]), np.array([*c_hi, r_hi]))
                try:
                    shape = PanShape(type="pan", radius=float(p[2]), wall_height=float(Hh), wall_thickness=t, bottom_thickness=t,
                                     handle_length=float(length), handle_width=float(width), handle_thickness=float(thickness))
                    fits.append(_Fit("pan", shape, np.array([p[0], p[1], zc]), yaw, False, score(pan_d(p)), p))
                except ValidationError:
                    pass

        if wanted & {"basket", "tray"}:
            cx, cy, yaw, X, Y = rect

            # the thickness stays: seen from one side, a wider box with thicker walls shows the
            # same outer front wall and inner back wall (only the thin rim tells them apart)
            t = min(t, 0.45 * Hh)

            def open_d(p: F) -> F:
                return _open_box_sdf(_local(pts, np.array([p[0], p[1], zc]), p[2]), p[3], p[4], Hh, t)

            side_hi = max(size_hi, 2 * t + 0.005)
            p = _refine(open_d, np.array([cx, cy, yaw, X, Y]), np.array([1e-4, 1e-4, 1e-3, 1e-4, 1e-4]),
                        np.array([*c_lo, -np.inf, 2 * t + 0.004, 2 * t + 0.004]), np.array([*c_hi, np.inf, side_hi, side_hi]))
            oyaw, oX, oY = _wrap_quarter(float(p[2]), float(p[3]), float(p[4]))
            roomy = min(oX, oY) - 2 * t >= _MIN_CAVITY_M  # a thin slab leaning in its box is no basket
            tray = Hh <= cfg.tray_max_height_m
            kind = "tray" if (tray and "tray" in wanted) or "basket" not in wanted else "basket"
            try:
                if not roomy:
                    raise ValueError("no room for a cavity")
                if kind == "tray":
                    shape: Any = TrayShape(type="tray", size=(oX, oY), height=float(Hh), thickness=t)
                else:
                    shape = BasketShape(type="basket", inner_size=(oX - 2 * t, oY - 2 * t, float(Hh) - t), wall_thickness=t)
                fits.append(_Fit(kind, shape, np.array([p[0], p[1], zc]), oyaw, False, score(open_d(p)), p))
            except ValueError:  # pydantic's ValidationError is one
                pass
        return fits

    @staticmethod
    def _round_start(distance: Callable[[F], F], picture: _Picture, cx: float, cy: float, R: float, t: float,
                     params: Callable[[F, float, float], list[float]]) -> F:
        """The best start on a small grid of radius, wall thickness and centre shifts along
        the view: the distance to a wall outline has local minima where the outer front wall
        and the inner back wall swap roles."""
        towards = picture.camera_T[:2] - np.array([cx, cy])
        towards /= max(np.linalg.norm(towards), 1e-9)
        best, best_cost = None, np.inf
        for dr in (-0.003, -0.0015, 0.0, 0.0015, 0.003):
            for th in (0.5 * t, t, 1.5 * t, 2.5 * t):
                for shift in (-0.002, 0.0, 0.002):
                    p = np.array(params(np.array([cx, cy]) + shift * towards, max(R + dr, 2.5 * th), th), float)
                    a = np.abs(distance(p))
                    cost = float(np.where(a <= _HUBER_M, 0.5 * a * a, _HUBER_M * (a - 0.5 * _HUBER_M)).sum())
                    if cost < best_cost:
                        best, best_cost = p, cost
        assert best is not None
        return best

    def _handle(self, pts: F, view: _View, cx: float, cy: float, R: float) -> tuple[float, float, float] | None:
        """A pan's handle: points near the rim height well outside the rim, in one narrow
        direction. Returns its yaw, length beyond the wall and width, or None."""
        rel = pts[:, :2] - np.array([cx, cy])
        radial = np.linalg.norm(rel, axis=1)
        outside = (radial > R + 0.01) & (pts[:, 2] > view.support_m + 0.4 * view.height_m)
        if outside.sum() < max(15, 0.02 * len(pts)):
            return None
        unit = rel[outside] / radial[outside, None]
        mean = unit.mean(axis=0)
        if np.linalg.norm(mean) < 0.9:  # not one direction
            return None
        yaw = math.atan2(mean[1], mean[0])
        u = np.array([math.cos(yaw), math.sin(yaw)])
        across = rel[outside] @ np.array([-u[1], u[0]])
        length = float(np.percentile(rel[outside] @ u, 99)) - R
        width = float(np.clip(np.percentile(across, 98) - np.percentile(across, 2) + 0.002, 0.01, 0.08))
        if length < max(0.03, 1.5 * width):
            return None
        return yaw, length, width

    def _seen_through(self, picture: _Picture, view: _View, fit: _Fit) -> float:
        """Share of a candidate's volume (a grid of samples inside its convex parts) where
        the camera sees past it: the depth at the sample's pixel lies more than
        ``free_space_tolerance_m`` beyond the sample. A right shape hides behind what the
        picture shows; a wrong one sticks out where the camera sees the table (a box's
        corners round a disc) or fills what it sees into (a solid over a container's cavity)."""
        parts = shape_parts(fit.shape)
        X_TO = np.eye(4)
        X_TO[:3, :3] = _rot_z(fit.yaw) @ (_LYING if fit.lying else np.eye(3))
        X_TO[:3, 3] = fit.centre_T
        boxes = [part_aabb(part, X_TO) for part in parts]
        low, high = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
        axes = [np.linspace(low[i], high[i], n) for i, n in enumerate((16, 16, 10))]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        samples = grid[parts_contain(parts, (grid - X_TO[:3, 3]) @ X_TO[:3, :3])]
        if len(samples) == 0:
            return 0.0
        obs = picture.observation
        uv, z_model = project(picture.frame.to_W(samples), obs.intrinsics, obs.X_WC)
        H, W = obs.depth.shape
        ok = np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        if not ok.any():
            return 0.0
        col, row = uv[ok, 0].astype(int), uv[ok, 1].astype(int)
        judged = picture.valid[row, col]
        past = judged & (obs.depth[row, col] > z_model[ok] + self.config.free_space_tolerance_m)
        return float(past.sum() / len(samples))

    # -- completion and fallbacks --------------------------------------------------------------

    def _restore_eroded_sides(self, picture: _Picture, view: _View, fit: _Fit) -> _Fit:
        """Give back what the mask's erosion took from a box's (or open box's) sides that the
        camera does not face: those sides are where the top's outline meets the background,
        and eroding the mask moved them in by ``erode_px`` pixels (a side the camera faces is
        placed by the points on it)."""
        px = self.config.erode_px
        if px <= 0:
            return fit
        t = self.config.wall_thickness_m
        if fit.kind == "box":
            X, Y, Hh = fit.shape.size
        elif fit.kind == "tray":
            (X, Y), Hh = fit.shape.size, fit.shape.height
        else:
            X, Y = fit.shape.inner_size[0] + 2 * t, fit.shape.inner_size[1] + 2 * t
            Hh = fit.shape.inner_size[2] + t
        centre = fit.centre_T.copy()
        top = centre[2] + 0.5 * Hh
        axes = [np.array([math.cos(fit.yaw), math.sin(fit.yaw)]), np.array([-math.sin(fit.yaw), math.cos(fit.yaw)])]
        extents = [X, Y]
        obs = picture.observation
        for i in (0, 1):
            for sign in (1.0, -1.0):
                n = sign * axes[i]
                edge = np.array([*(fit.centre_T[:2] + 0.5 * extents[i] * n), top])
                if n @ (picture.camera_T[:2] - edge[:2]) > 0:  # the camera faces this side
                    continue
                probe = picture.frame.to_W(np.array([edge, edge + 0.01 * np.array([*n, 0.0])]))
                uv, _ = project(probe, obs.intrinsics, obs.X_WC)
                pixels = float(np.linalg.norm(uv[1] - uv[0]))
                if not np.isfinite(pixels) or pixels < 1e-6:
                    continue
                grow = min(px * 0.01 / pixels, 0.01)
                extents[i] += grow
                centre[:2] += 0.5 * grow * n
        X, Y = extents
        if fit.kind == "box":
            shape: Any = BoxShape(type="box", size=(float(X), float(Y), float(Hh)))
        elif fit.kind == "tray":
            shape = TrayShape(type="tray", size=(float(X), float(Y)), height=float(Hh), thickness=fit.shape.thickness)
        else:
            shape = BasketShape(type="basket", inner_size=(float(X - 2 * t), float(Y - 2 * t), fit.shape.inner_size[2]),
                                wall_thickness=fit.shape.wall_thickness)
        return _Fit(fit.kind, shape, centre, fit.yaw, False, fit.residual_m, fit.params)

    def _complete_box(self, picture: _Picture, view: _View, fit: _Fit) -> _Fit:
        """Grow each side of a box whose grown part the camera could not have seen (hidden
        behind something nearer, or under an occluder), up to ``max_hidden_extension_m`` and
        to the box's other horizontal extent."""
        cfg = self.config
        if cfg.max_hidden_extension_m <= 0:
            return fit
        X, Y, Hh = fit.shape.size
        centre = fit.centre_T.copy()
        yaw = fit.yaw
        axes = [np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])]
        extents = [X, Y]
        step = 0.004
        for axis_index in (0, 1):
            for sign in (1.0, -1.0):
                grown = 0.0
                limit = min(cfg.max_hidden_extension_m, max(extents[1 - axis_index] - extents[axis_index], 0.0))
                while grown + step <= limit + 1e-9:
                    if not self._hidden(picture, view, centre, axes, extents, axis_index, sign, grown, step, Hh):
                        break
                    grown += step
                if grown > 0:
                    extents[axis_index] += grown
                    centre[:2] += 0.5 * grown * sign * axes[axis_index]
        if extents == [X, Y]:
            return fit
        shape = BoxShape(type="box", size=(float(extents[0]), float(extents[1]), float(Hh)))
        return _Fit("box", shape, centre, yaw, False, fit.residual_m, fit.params)

    def _hidden(self, picture: _Picture, view: _View, centre: F, axes: list[F], extents: list[float], axis_index: int,
                sign: float, grown: float, step: float, Hh: float) -> bool:
        """Whether the strip ``[grown, grown + step]`` beyond one side of the box is hidden
        from the camera: its top and outer face nowhere show the camera seeing past it."""
        a, b = axes[axis_index], axes[1 - axis_index]
        half_a, half_b = 0.5 * extents[axis_index], 0.5 * extents[1 - axis_index]
        across = np.linspace(-half_b, half_b, 9)
        bottom, top = view.support_m, view.support_m + Hh
        samples = []
        for offset in (half_a + grown + 0.5 * step, half_a + grown + step):
            for c in across:
                xy = centre[:2] + sign * offset * a + c * b
                samples.append([xy[0], xy[1], top])
        for z in np.linspace(bottom + 0.2 * Hh, top, 4):
            for c in across:
                xy = centre[:2] + sign * (half_a + grown + step) * a + c * b
                samples.append([xy[0], xy[1], z])
        samples_W = picture.frame.to_W(np.array(samples))
        obs = picture.observation
        uv, z_model = project(samples_W, obs.intrinsics, obs.X_WC)
        H, W = obs.depth.shape
        seen_through, judged = 0, 0
        for (u, v), zm in zip(uv, z_model):
            if not np.isfinite(u) or not (0 <= u < W and 0 <= v < H):
                continue
            col, row = int(u), int(v)
            if view.mask[row, col] or not picture.valid[row, col]:
                continue
            judged += 1
            if obs.depth[row, col] > zm + self.config.free_space_tolerance_m:
                seen_through += 1
        return judged > 0 and seen_through <= 0.2 * judged

    def _footprint_box(self, picture: _Picture, name: str, mask: B) -> _Fit:
        """A 1 cm box on the table under the mask: the mask's pixel rays cut with the plane."""
        obs = picture.observation
        rows, cols = np.nonzero(mask)
        K = obs.intrinsics
        rays_C = np.column_stack([(cols - K.cx) / K.fx, (rows - K.cy) / K.fy, np.ones(len(rows))])
        rays_T = rays_C @ obs.X_WC[:3, :3].T @ picture.frame.R_WT
        origin = picture.camera_T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -origin[2] / rays_T[:, 2]
        hits = origin + t[:, None] * rays_T
        hits = hits[np.isfinite(t) & (t > 0)]
        if len(hits) == 0:
            raise BadInputError(f"mask '{name}' has no depth and none of its pixels looks at the table",
                                "check the mask and the camera pose X_WC")
        xy = hits[:, :2]
        if len(xy) >= 3:
            cx, cy, yaw, X, Y = _min_area_rect(xy)
        else:
            (cx, cy), yaw, X, Y = xy.mean(axis=0), 0.0, 0.01, 0.01
        return _Fit("box", BoxShape(type="box", size=(max(X, 0.01), max(Y, 0.01), 0.01)), np.array([cx, cy, 0.005]),
                    yaw, False, float("inf"))

    def _mesh(self, view: _View, residual: float) -> _Fit:
        """The convex hull of the points' footprint extruded from the support to the top,
        written to ``mesh_dir/<name>.stl``."""
        import trimesh

        cfg = self.config
        assert cfg.mesh_dir is not None
        hull = cv2.convexHull(view.points[:, :2].astype(np.float32)).reshape(-1, 2).astype(float)
        centre_xy = 0.5 * (hull.min(axis=0) + hull.max(axis=0))
        h = view.height_m
        ring = hull - centre_xy
        if len(ring) < 3:  # a degenerate footprint: a 1 cm square
            ring = np.array([[-0.005, -0.005], [0.005, -0.005], [0.005, 0.005], [-0.005, 0.005]])
        x, y = ring[:, 0], ring[:, 1]
        if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:  # counter-clockwise seen from above
            ring = ring[::-1]
        n = len(ring)
        vertices = np.vstack([np.column_stack([ring, np.full(n, -0.5 * h)]), np.column_stack([ring, np.full(n, 0.5 * h)])])
        faces = [[0, i + 1, i] for i in range(1, n - 1)]  # bottom, facing down
        faces += [[n, n + i, n + i + 1] for i in range(1, n - 1)]  # top, facing up
        for i in range(n):  # sides, facing out
            j = (i + 1) % n
            faces += [[i, j, n + j], [i, n + j, n + i]]
        mesh = trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)
        folder = Path(cfg.mesh_dir).resolve()
        folder.mkdir(parents=True, exist_ok=True)
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in view.name)
        path = folder / f"{safe}.stl"
        mesh.export(path)
        shape = MeshShape(type="mesh", path=path)
        return _Fit("mesh", shape, np.array([centre_xy[0], centre_xy[1], view.support_m + 0.5 * h]), 0.0, False, residual)
