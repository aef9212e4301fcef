"""Rigid-body conversions: the one module that does quaternion math.

Conventions (DESIGN.md section 2): a single pose is a 4x4 homogeneous matrix ``X_AB``; a batch
of poses is an array ``(..., 7)`` = ``[x, y, z, qw, qx, qy, qz]`` (scalar-first unit
quaternion). Rotation vectors are axis * angle in radians. All functions broadcast over leading
dimensions and return new arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

F = NDArray[np.float64]

IDENTITY_POSE: F = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def normalize_quat(q: ArrayLike) -> F:
    """Unit quaternions ``(..., 4)`` with a non-negative scalar part (one of the two covers)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> F:
    """Hamilton product ``a * b`` of quaternions ``(..., 4)``: rotate by ``b`` then by ``a``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> F:
    """Inverse of unit quaternions ``(..., 4)``."""
    q = np.array(q, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


def quat_to_matrix(q: ArrayLike) -> F:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)`` (normalized first)."""
    w, x, y, z = np.moveaxis(normalize_quat(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(R: ArrayLike) -> F:
    """Quaternions ``(..., 4)`` from rotation matrices ``(..., 3, 3)`` (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack(
        [
            np.stack([1 + trace, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    # Pick the numerically largest of the four equivalent formulas per element.
    pick = np.argmax(np.stack([trace, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(candidates, pick[..., None, None], axis=-2)[..., 0, :]
    return normalize_quat(q)


def quat_from_rotvec(rotvec: ArrayLike) -> F:
    """Quaternions ``(..., 4)`` from rotation vectors ``(..., 3)`` (axis * angle, rad)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0; use the Taylor series near zero.
    small = angle < 1e-8
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), rotvec * scale], axis=-1)


def rotvec_from_quat(q: ArrayLike) -> F:
    """Rotation vectors ``(..., 3)`` with angle in [0, pi] from quaternions ``(..., 4)``."""
    q = normalize_quat(q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    scale = np.where(small, 2.0 / np.where(small, w, 1.0), angle / np.where(small, 1.0, s))
    return xyz * scale


def quat_angle(a: ArrayLike, b: ArrayLike) -> F:
    """Geodesic angle (rad, in [0, pi]) between quaternions ``(..., 4)``."""
    dot = np.abs(np.sum(normalize_quat(a) * normalize_quat(b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def pose_to_matrix(pose: ArrayLike) -> F:
    """Homogeneous matrices ``(..., 4, 4)`` from poses ``(..., 7)``."""
    pose = np.asarray(pose, dtype=np.float64)
    X = np.zeros(pose.shape[:-1] + (4, 4))
    X[..., :3, :3] = quat_to_matrix(pose[..., 3:])
    X[..., :3, 3] = pose[..., :3]
    X[..., 3, 3] = 1.0
    return X


def matrix_to_pose(X: ArrayLike) -> F:
    """Poses ``(..., 7)`` from homogeneous matrices ``(..., 4, 4)``."""
    X = np.asarray(X, dtype=np.float64)
    return np.concatenate([X[..., :3, 3], matrix_to_quat(X[..., :3, :3])], axis=-1)


def compose_poses(X_AB: ArrayLike, X_BC: ArrayLike) -> F:
    """``X_AC = X_AB * X_BC`` for poses ``(..., 7)``."""
    X_AB = np.asarray(X_AB, dtype=np.float64)
    X_BC = np.asarray(X_BC, dtype=np.float64)
    p = X_AB[..., :3] + np.einsum("...ij,...j->...i", quat_to_matrix(X_AB[..., 3:]), X_BC[..., :3])
    return np.concatenate([p, normalize_quat(quat_multiply(X_AB[..., 3:], X_BC[..., 3:]))], axis=-1)


def invert_pose(X_AB: ArrayLike) -> F:
    """``X_BA`` from ``X_AB`` for poses ``(..., 7)``."""
    X_AB = np.asarray(X_AB, dtype=np.float64)
    q_BA = quat_conjugate(normalize_quat(X_AB[..., 3:]))
    p = -np.einsum("...ij,...j->...i", quat_to_matrix(q_BA), X_AB[..., :3])
    return np.concatenate([p, q_BA], axis=-1)


def transform_points(X_AB: ArrayLike, p_B: ArrayLike) -> F:
    """Points ``(..., N, 3)`` in frame A from points in frame B; ``X_AB`` is ``(..., 7)``."""
    X_AB = np.asarray(X_AB, dtype=np.float64)
    R = quat_to_matrix(X_AB[..., 3:])
    return np.einsum("...ij,...nj->...ni", R, np.asarray(p_B, dtype=np.float64)) + X_AB[..., None, :3]


def is_valid_pose(pose: ArrayLike, atol: float = 1e-6) -> bool:
    """True when every pose ``(..., 7)`` is finite with a unit quaternion."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape[-1:] != (7,) or not np.all(np.isfinite(pose)):
        return False
    return bool(np.all(np.abs(np.linalg.norm(pose[..., 3:], axis=-1) - 1.0) < atol))
