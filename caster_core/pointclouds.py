"""Points from an RGB-D picture: per-pixel world points and the table plane.

Shared by the perception plugins that work from geometry (segmenters, twin builders). Points
are in the world frame ``W`` (m); a pixel without depth has NaN coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.types import Observation

F = NDArray[np.float64]

__all__ = ["Plane", "depth_jumps", "fit_plane_ransac", "pixel_points_W", "table_plane"]


def pixel_points_W(observation: Observation) -> F:
    """World points ``(H, W, 3)`` (m) of every pixel; NaN where the depth is 0 or not finite."""
    depth = observation.depth.astype(float)
    H, W = depth.shape
    K = observation.intrinsics
    rows, cols = np.mgrid[0:H, 0:W].astype(float)
    valid = np.isfinite(depth) & (depth > 0)
    z = np.where(valid, depth, np.nan)
    p_C = np.stack([(cols - K.cx) / K.fx * z, (rows - K.cy) / K.fy * z, z], axis=-1)
    X_WC = observation.X_WC
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3]


def depth_jumps(depth: NDArray[np.floating], jump_m: float) -> NDArray[np.bool_]:
    """``bool (H, W)``: both pixels of every pair of 4-neighbours whose depths (m) differ by
    more than ``jump_m`` (an object's outline against what lies behind it)."""
    depth = np.asarray(depth)
    jump = np.zeros(depth.shape, bool)
    rows = np.abs(np.diff(depth, axis=0)) > jump_m
    cols = np.abs(np.diff(depth, axis=1)) > jump_m
    jump[1:] |= rows
    jump[:-1] |= rows
    jump[:, 1:] |= cols
    jump[:, :-1] |= cols
    return jump


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . p = offset`` in ``W`` (``normal`` unit, pointing up: z >= 0)."""

    normal: tuple[float, float, float]
    offset: float

    def height(self, points_W: F) -> F:
        """Signed distance (m) of points ``(..., 3)`` above the plane."""
        return np.asarray(points_W, float) @ np.asarray(self.normal) - self.offset

    @property
    def tilt_rad(self) -> float:
        """Angle between the plane's normal and ``W``'s z axis."""
        return float(np.arccos(np.clip(self.normal[2], -1.0, 1.0)))


def fit_plane_ransac(points_W: F, threshold_m: float, iterations: int, seed: int,
                     max_tilt_rad: float = np.pi / 2) -> tuple[Plane, NDArray[np.bool_]]:
    """The plane with the most inliers (within ``threshold_m``) among ``iterations`` random
    3-point hypotheses whose normal is within ``max_tilt_rad`` of ``W``'s z axis, refined by a
    least-squares fit to its inliers. ``points_W`` ``(N, 3)`` finite. Returns the plane and the
    inlier mask ``(N,)``. Raises BadInputError when fewer than 3 points are given or no
    hypothesis is tilted less than ``max_tilt_rad``."""
    points = np.asarray(points_W, float).reshape(-1, 3)
    if len(points) < 3:
        raise BadInputError(f"only {len(points)} points with depth: a plane needs at least 3",
                            "check that the observation's depth is in metres and not all 0")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(points), size=(iterations, 3))
    a, b, c = points[picks[:, 0]], points[picks[:, 1]], points[picks[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    usable = norms > 1e-12
    normals[usable] /= norms[usable, None]
    normals *= np.where(normals[:, 2:3] < 0, -1.0, 1.0)
    usable &= normals[:, 2] >= np.cos(max_tilt_rad)
    if not usable.any():
        raise BadInputError(f"no plane within {np.degrees(max_tilt_rad):.0f} deg of horizontal in the picture",
                            "check X_WC: W's z axis must point up, away from the table")
    # score hypotheses on an even subsample: same winner for large pictures, far cheaper
    sample = points[:: max(1, len(points) // 20000)]
    best, best_count = -1, -1
    for i in np.flatnonzero(usable):
        count = int(np.count_nonzero(np.abs(sample @ normals[i] - normals[i] @ a[i]) <= threshold_m))
        if count > best_count:
            best, best_count = i, count
    inliers = np.abs(points @ normals[best] - normals[best] @ a[best]) <= threshold_m
    centroid = points[inliers].mean(axis=0)
    _, _, vt = np.linalg.svd(points[inliers] - centroid, full_matrices=False)
    normal = vt[2] * (1.0 if vt[2, 2] >= 0 else -1.0)
    plane = Plane(normal=tuple(float(v) for v in normal), offset=float(normal @ centroid))
    return plane, np.abs(plane.height(points)) <= threshold_m


def table_plane(points_W: F, threshold_m: float = 0.004, iterations: int = 300, seed: int = 0,
                max_tilt_rad: float = np.radians(20.0)) -> tuple[Plane, NDArray[np.bool_]]:
    """The table top among pixel points ``(H, W, 3)`` (NaN = no depth): the largest nearly
    horizontal plane (:func:`fit_plane_ransac`). Returns the plane and the inlier mask
    ``(H, W)``."""
    grid = np.asarray(points_W, float)
    valid = np.isfinite(grid).all(axis=-1)
    plane, inliers = fit_plane_ransac(grid[valid], threshold_m, iterations, seed, max_tilt_rad)
    mask = np.zeros(grid.shape[:-1], bool)
    mask[valid] = inliers
    return plane, mask
