"""Pixels, depth and the world: pinhole projection with the camera pose ``X_WC`` (OpenCV axes:
x right, y down, z forward), and the affine fit that makes an estimated depth map metric.

Pixels are ``(u, v)`` = (column, row); depths are camera-frame z in metres; 0 marks an unknown
depth pixel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import invert_pose, matrix_to_pose, transform_points
from caster_core.types import CameraIntrinsics

F = NDArray[np.float64]

__all__ = ["align_depth", "back_project", "project"]


def project(points_W: F, intrinsics: CameraIntrinsics, X_WC: F) -> tuple[F, F]:
    """Pixel coordinates ``(N, 2)`` (u right, v down) and camera depths ``(N,)`` (m) of world
    points ``(N, 3)``; points at or behind the camera get NaN pixel coordinates."""
    X_CW = invert_pose(matrix_to_pose(X_WC))
    p_C = transform_points(X_CW, np.asarray(points_W, float).reshape(-1, 3))
    z = p_C[:, 2]
    safe = np.where(z > 1e-9, z, np.nan)
    uv = np.stack([intrinsics.fx * p_C[:, 0] / safe + intrinsics.cx, intrinsics.fy * p_C[:, 1] / safe + intrinsics.cy], axis=-1)
    return uv, z


def back_project(uv: F, depth: F, intrinsics: CameraIntrinsics, X_WC: F) -> F:
    """World points ``(N, 3)`` of pixels ``(N, 2)`` at camera depths ``(N,)`` (m)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    z = np.asarray(depth, float).reshape(-1)
    p_C = np.stack([(uv[:, 0] - intrinsics.cx) / intrinsics.fx * z, (uv[:, 1] - intrinsics.cy) / intrinsics.fy * z, z], axis=-1)
    return transform_points(matrix_to_pose(X_WC), p_C)


def align_depth(depth: NDArray[np.float32], reference: NDArray[np.float32], background: NDArray[np.bool_],
                samples: int, iterations: int) -> tuple[float, float]:
    """Scale ``a`` and shift ``b`` (m) with ``reference ~ a * depth + b`` over ``background``
    pixels ``(H, W)`` valid in both (Huber IRLS on up to ``samples`` evenly spaced pixels).
    Raises BadInputError when too few pixels overlap or the fitted scale is not positive."""
    valid = background & (depth > 0) & (reference > 0) & np.isfinite(depth) & np.isfinite(reference)
    x, y = depth[valid].astype(float), reference[valid].astype(float)
    if len(x) < 10:
        raise BadInputError("too few background pixels with depth to align the video depth",
                            "the video depth and the observation depth must overlap outside the object masks")
    if len(x) > samples:
        pick = np.linspace(0, len(x) - 1, samples).astype(int)
        x, y = x[pick], y[pick]
    A = np.stack([x, np.ones_like(x)], 1)
    w = np.ones_like(x)
    a, b = 1.0, 0.0
    for _ in range(iterations):
        sw = np.sqrt(w)
        a, b = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0]
        r = np.abs(y - (a * x + b))
        c = 1.345 * (1.4826 * np.median(r) + 1e-6)
        w = np.minimum(1.0, c / np.maximum(r, 1e-12))
    if not a > 0:
        raise BadInputError(f"the video depth fits the observed depth with scale {a:.3g} <= 0",
                            "depth estimators must return depth (growing with distance), not disparity")
    return float(a), float(b)
