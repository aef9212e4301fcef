"""The feature layout both extractors share, the rotation mean and the weighted cost.

A relation ``(target T, context C, dimensions)`` becomes, per frame, these columns in order:

- one column per position dimension among ``x``, ``y``, ``z`` (in that order): the target's
  position minus the context's, ``p_WT - p_WC``, in ``W`` axes, metres (context ``None`` =
  the world origin);
- when ``rotation`` is a dimension, 9 columns: the relative rotation
  ``R_CT = R_WC^T R_WT`` (``R_WC`` = identity for the world), row-major
  ``R00, R01, R02, R10, ..., R22``, each times ``rotation_scale_m`` (metres).

The relations' columns follow each other in the order of ``FeatureReference.relations``. The
per-frame Euclidean distance between two such feature vectors is then a length in metres:
position error plus ``rotation_scale_m * ||R_a - R_b||_F``, and ``||R_a - R_b||_F =
2 sqrt(2) sin(theta / 2)`` grows monotonically with the angle ``theta`` between them, with no
wrap-around.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import quat_to_matrix
from caster_core.types import FeatureReference, Relation

__all__ = [
    "AXES",
    "RelationColumns",
    "layout_of",
    "layout_metadata",
    "relative_state",
    "encode",
    "features_of_poses",
    "chordal_mean",
    "weighted_cost",
]

F = NDArray[np.float64]

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class RelationColumns:
    """Where one relation's features sit: columns ``start:stop`` of the feature vector;
    ``axes`` the indices (0 = x, 1 = y, 2 = z) of its position columns, in order;
    ``rotation`` whether the 9 rotation columns follow them."""

    relation: Relation
    start: int
    stop: int
    axes: tuple[int, ...]
    rotation: bool

    @property
    def label(self) -> str:
        return f"{self.relation.target}-{self.relation.context or 'W'}"

    def column_names(self) -> list[str]:
        names = [f"{self.label}.{AXES[axis]}" for axis in self.axes]
        if self.rotation:
            names += [f"{self.label}.R{i}{j}" for i in range(3) for j in range(3)]
        return names


def layout_of(relations: Sequence[Relation]) -> tuple[RelationColumns, ...]:
    """The columns of each relation, one after the other (see the module docstring)."""
    out = []
    start = 0
    for relation in relations:
        axes = tuple(i for i, axis in enumerate(AXES) if axis in relation.dimensions)
        rotation = "rotation" in relation.dimensions
        stop = start + len(axes) + (9 if rotation else 0)
        out.append(RelationColumns(relation, start, stop, axes, rotation))
        start = stop
    return tuple(out)


def layout_metadata(layout: Sequence[RelationColumns], rotation_scale_m: float) -> dict[str, Any]:
    """JSON-compatible description of ``layout`` for ``FeatureReference.metadata``:
    ``columns`` (one name per column, ``<target>-<context or W>.<x|y|z|Rij>``),
    ``relation_columns`` (per relation: target, context, dimensions, start, stop) and
    ``rotation_scale_m``."""
    return {
        "columns": [name for columns in layout for name in columns.column_names()],
        "relation_columns": [
            {
                "target": c.relation.target,
                "context": c.relation.context,
                "dimensions": list(c.relation.dimensions),
                "start": c.start,
                "stop": c.stop,
            }
            for c in layout
        ],
        "rotation_scale_m": float(rotation_scale_m),
    }


def relative_state(poses_WT: F, poses_WC: F | None) -> tuple[F, F]:
    """Position ``p_WT - p_WC`` ``(..., 3)`` (m, ``W`` axes) and rotation
    ``R_CT = R_WC^T R_WT`` ``(..., 3, 3)`` of target poses ``(..., 7)`` relative to context poses
    ``(..., 7)`` (broadcast); ``None`` = the world frame."""
    poses_WT = np.asarray(poses_WT, float)
    R_WT = quat_to_matrix(poses_WT[..., 3:])
    if poses_WC is None:
        return poses_WT[..., :3].copy(), R_WT
    poses_WC = np.asarray(poses_WC, float)
    R_WC = quat_to_matrix(poses_WC[..., 3:])
    return poses_WT[..., :3] - poses_WC[..., :3], np.swapaxes(R_WC, -1, -2) @ R_WT


def encode(columns: RelationColumns, position: F, rotation: F, rotation_scale_m: float) -> F:
    """The relation's feature columns ``(..., stop - start)`` from a relative position
    ``(..., 3)`` and rotation ``(..., 3, 3)``."""
    parts = [position[..., list(columns.axes)]]
    if columns.rotation:
        parts.append(rotation_scale_m * rotation.reshape(*rotation.shape[:-2], 9))
    return np.concatenate(parts, axis=-1)


def _index(names: Sequence[str], name: str, relation: Relation) -> int:
    try:
        return list(names).index(name)
    except ValueError:
        raise BadInputError(
            f"object_poses lack '{name}', which the relation {relation.target}->{relation.context or 'W'} needs "
            f"(object_names: {list(names)})",
            f"pass the poses of '{name}' along with the other objects",
        ) from None


def features_of_poses(
    object_poses: F,
    object_names: Sequence[str],
    relations: Sequence[Relation],
    rotation_scale_m: float,
    fixed_poses_W: Mapping[str, Sequence[float]] | None = None,
) -> F:
    """Features ``(B, T, k)`` of object poses ``(B, T, M, 7)`` in ``W``, laid out by
    :func:`layout_of`. A context missing from ``object_names`` but listed in ``fixed_poses_W``
    (a fixture welded to the world, which simulators do not report) is held at that pose; any
    other missing object is a :class:`BadInputError` naming it."""
    poses = np.asarray(object_poses, float)
    names = list(object_names)
    if poses.ndim != 4 or poses.shape[-1] != 7 or poses.shape[2] != len(names):
        raise BadInputError(
            f"object_poses must be (B, T, {len(names)}, 7) for {len(names)} object names, got {poses.shape}",
            "pass poses (B, T, M, 7) with one name per object of axis 2",
        )
    fixed = dict(fixed_poses_W or {})
    out = []
    for columns in layout_of(relations):
        relation = columns.relation
        target = poses[:, :, _index(names, relation.target, relation)]
        context: F | None = None
        if relation.context is not None:
            if relation.context not in names and relation.context in fixed:
                context = np.asarray(fixed[relation.context], float)
            else:
                context = poses[:, :, _index(names, relation.context, relation)]
        position, rotation = relative_state(target, context)
        out.append(encode(columns, position, rotation, rotation_scale_m))
    if not out:
        raise BadInputError("the reference names no relation", "fit the extractor before asking for features")
    return np.concatenate(out, axis=-1)


def chordal_mean(rotations: F, weights: F | None = None) -> F:
    """The chordal L2 mean of rotation matrices ``(N, ..., 3, 3)`` over axis 0: the rotation
    closest in Frobenius norm to their (weighted) sum, found by SVD, ``U diag(1, 1, det(U V^T))
    V^T`` for ``sum = U S V^T``. Always a proper rotation (det = +1); ``weights`` ``(N, ...)``
    (default all 1) may hold zeros to leave entries out."""
    rotations = np.asarray(rotations, float)
    w = np.ones(rotations.shape[:-2]) if weights is None else np.asarray(weights, float)
    total = np.einsum("n...,n...ij->...ij", w, rotations)
    U, _, Vt = np.linalg.svd(total)
    sign = np.sign(np.linalg.det(U @ Vt))
    sign = np.where(sign == 0, 1.0, sign)
    U = U.copy()
    U[..., :, 2] *= sign[..., None]
    return U @ Vt


def weighted_cost(features: F, reference: FeatureReference) -> F:
    """Costs ``(B,)`` of features ``(B, T, k)`` against ``reference``:
    ``sum_t w_t ||f_t - ref_t||_2 / sum_t w_t`` (metres for the layouts of this package),
    ``w_t = reference.weights``."""
    features = np.asarray(features, float)
    ref = reference.reference
    if features.ndim != 3 or features.shape[1:] != ref.shape:
        raise BadInputError(
            f"features must be (B, {ref.shape[0]}, {ref.shape[1]}) like the reference, got {features.shape}",
            "compute the features on the reference's clock with the extractor that made the reference",
        )
    total = float(reference.weights.sum())
    if total <= 0.0:
        raise BadInputError("the reference's weights are all zero", "refit the reference; its weights must not all vanish")
    distance = np.linalg.norm(features - ref[None], axis=-1)
    return (distance @ reference.weights) / total
