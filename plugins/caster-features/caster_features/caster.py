"""The FeatureExtractor ``caster``: task relations aggregated across videos, with weights that
fall exponentially where the videos disagree.

For each relation ``r`` (target ``T``, context ``C``, dimensions) and video ``k`` the relation
trajectory ``f_{k,t}`` is laid out as in :mod:`caster_features.encoding`: ``p_WT - p_WC`` (m,
``W`` axes) along the relation's x/y/z, then ``rotation_scale_m * R_CT`` (9 entries,
``R_CT = R_WC^T R_WT``) when ``rotation`` is a dimension. The context's pose is its track
when the video tracks it, otherwise its scene pose, held.

Usable frames: frame ``t`` of video ``k`` counts for relation ``r`` when the target's track is
visible with confidence ``>= min_confidence`` (and so is the context's, when tracked). ``U_{r,t}``
is the set of usable videos; when it is empty every video is used at that frame (the frame is
listed in ``metadata["fallback_frames"]``).

Aggregation per frame over ``U_{r,t}``: the per-axis median of the positions, and the chordal L2
mean of the rotations (the SVD projection of their sum onto SO(3), see
:func:`~caster_features.encoding.chordal_mean`).

Weights: ``d_t = sum_r (1 / |U_{r,t}|) sum_{k in U_{r,t}} ||f^r_{k,t} - ref^r_t||^2`` (m^2, the
mean squared feature distance of the videos from the reference, summed over relations) and
``w_t = exp(-d_t / temperature_m2)``. With one video, ``d_t = 0`` and every ``w_t = 1``. Should
every ``w_t`` underflow to 0 (d_t above ~745 temperatures at every frame) the weights are
``exp(-(d_t - min_t d_t) / temperature_m2)`` instead: a constant factor, so
:func:`~caster_features.encoding.weighted_cost` is unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.types import FeatureReference, ObjectTrack, Relation
from caster_features.encoding import (
    RelationColumns,
    chordal_mean,
    encode,
    features_of_poses,
    layout_metadata,
    layout_of,
    relative_state,
)
from caster_features.specs import CasterFeaturesConfig

__all__ = ["CasterFeatureExtractor", "check_relations", "require_targets", "stack_tracks"]

F = NDArray[np.float64]


def check_relations(relations: Sequence[Relation], task: TaskSpec, source: str) -> tuple[Relation, ...]:
    """``relations`` as a tuple, after checking it is non-empty and names scene objects."""
    relations = tuple(relations)
    if not relations:
        raise BadInputError(f"{source} proposed no relation for task '{task.name}'", "give the task `relations` or use another proposer")
    names = set(task.scene.object_names())
    for relation in relations:
        for name in (relation.target, relation.context):
            if name is not None and name not in names:
                raise BadInputError(
                    f"{source} proposed a relation {relation.target}->{relation.context or 'W'} over '{name}', "
                    f"which is not an object of the scene {sorted(names)}",
                )
    return relations


def require_targets(tracks: Sequence[Mapping[str, ObjectTrack]], relations: Sequence[Relation]) -> None:
    """Raise a :class:`BadInputError` naming the video and object when a video lacks the track
    of a relation's target."""
    for k, video in enumerate(tracks):
        for relation in relations:
            if relation.target not in video:
                raise BadInputError(
                    f"video {k} has no track of '{relation.target}', the target of relation "
                    f"{relation.target}->{relation.context or 'W'} (tracks: {sorted(video)})",
                    f"track '{relation.target}' in every video, or drop the videos that lose it",
                )


def _num_frames(tracks: Sequence[Mapping[str, ObjectTrack]], needed: Sequence[str]) -> int:
    """The common length ``T`` of the needed tracks of every video; errors name the culprit."""
    if len(tracks) == 0:
        raise BadInputError("fit needs the tracks of at least one video, got none", "keep at least one video before fitting")
    T: int | None = None
    first = ""
    for k, video in enumerate(tracks):
        for name in needed:
            if name not in video:
                continue
            n = video[name].num_frames
            if T is None:
                T, first = n, f"video {k} '{name}'"
            elif n != T:
                raise BadInputError(
                    f"tracks of different lengths: video {k} '{name}' has {n} frames, {first} has {T}",
                    "resample every track to the video clock before fitting",
                )
    if T is None:
        raise BadInputError(f"no video tracks any of {sorted(set(needed))}", "track the task's target objects")
    return T


def stack_tracks(
    tracks: Sequence[Mapping[str, ObjectTrack]],
    relation: Relation,
    scene_poses_W: Mapping[str, F],
    min_confidence: float,
) -> tuple[F, F, NDArray[np.bool_]]:
    """Per video, the relation's relative position ``(K, T, 3)``, rotation ``(K, T, 3, 3)`` and
    usable-frame mask ``(K, T)`` (target, and tracked context, visible with confidence
    ``>= min_confidence``). The context is its track when tracked, else its scene pose."""
    positions, rotations, usable = [], [], []
    require_targets(tracks, [relation])
    for video in tracks:
        target = video[relation.target]
        ok = target.visibility & (target.confidence >= min_confidence)
        context: F | None = None
        if relation.context is not None:
            if relation.context in video:
                track = video[relation.context]
                context = track.poses_W
                ok = ok & track.visibility & (track.confidence >= min_confidence)
            else:
                context = scene_poses_W[relation.context]
        position, rotation = relative_state(target.poses_W, context)
        positions.append(position)
        rotations.append(rotation)
        usable.append(ok)
    return np.stack(positions), np.stack(rotations), np.stack(usable)


class CasterFeatureExtractor:
    """Relations from the configured RelationProposer, aggregated across ``K`` videos (median
    position, chordal-mean rotation), weighted by ``w_t = exp(-d_t / temperature_m2)``; see the
    module docstring for the formulas and :mod:`caster_features.encoding` for the layout.

    ``fit(tracks of K videos, task)`` -> ``FeatureReference`` with ``reference`` ``(T, k)``,
    ``weights`` ``(T,)`` in (0, 1], and metadata ``columns``, ``relation_columns``,
    ``rotation_scale_m``, ``temperature_m2``, ``num_videos``, ``dispersion_m2`` (``d_t``,
    ``T`` floats), ``usable_videos`` (per relation, ``T`` counts), ``fallback_frames`` (per
    relation, the frames where no video was usable), ``fixed_poses_W`` (fixture contexts).
    ``features(object_poses (B, T, M, 7), object_names, reference)`` -> ``(B, T, k)``.
    """

    def __init__(self, config: CasterFeaturesConfig) -> None:
        self.config = config
        self._proposer: Any | None = None

    def _relations(self, task: TaskSpec) -> tuple[Relation, ...]:
        if self._proposer is None:
            self._proposer = Registry.discover().create(
                "relation_proposer", self.config.relation_proposer, self.config.relation_proposer_config
            )
        return check_relations(self._proposer.propose(task), task, f"relation proposer '{self.config.relation_proposer}'")

    def fit(self, tracks: Sequence[Mapping[str, ObjectTrack]], task: TaskSpec) -> FeatureReference:
        if len(tracks) == 0:
            raise BadInputError("fit needs the tracks of at least one video, got none", "keep at least one video before fitting")
        relations = self._relations(task)
        require_targets(tracks, relations)
        needed = [r.target for r in relations] + [r.context for r in relations if r.context is not None]
        T = _num_frames(tracks, needed)
        scene = {o.name: np.asarray(o.pose, float) for o in task.scene.objects}
        scale = self.config.rotation_scale_m
        layout = layout_of(relations)
        reference_parts: list[F] = []
        dispersion = np.zeros(T)
        usable_counts: list[list[int]] = []
        fallback: list[list[int]] = []
        for columns in layout:
            positions, rotations, usable = stack_tracks(tracks, columns.relation, scene, self.config.min_confidence)
            use = np.where(usable.any(axis=0, keepdims=True), usable, True)  # (K, T): fall back to all videos
            ref_r, d_r = _aggregate(columns, positions, rotations, use, scale)
            reference_parts.append(ref_r)
            dispersion += d_r
            usable_counts.append([int(n) for n in usable.sum(axis=0)])
            fallback.append([int(t) for t in np.flatnonzero(~usable.any(axis=0))])
        reference = np.concatenate(reference_parts, axis=1)
        weights = np.exp(-dispersion / self.config.temperature_m2)
        rescaled = not bool(np.any(weights > 0))
        if rescaled:
            weights = np.exp(-(dispersion - dispersion.min()) / self.config.temperature_m2)
        fixed = {
            r.context: [float(v) for v in scene[r.context]]
            for r in relations
            if r.context is not None and _is_fixed(task, r.context)
        }
        metadata = layout_metadata(layout, scale) | {
            "temperature_m2": float(self.config.temperature_m2),
            "min_confidence": float(self.config.min_confidence),
            "rotation_mean": "chordal L2 (SVD projection of the sum onto SO(3))",
            "num_videos": len(tracks),
            "dispersion_m2": [float(d) for d in dispersion],
            "weights_rescaled": rescaled,
            "usable_videos": usable_counts,
            "fallback_frames": fallback,
            "fixed_poses_W": fixed,
        }
        return FeatureReference(reference=reference, weights=weights, relations=relations, metadata=metadata)

    def features(
        self, object_poses: NDArray[np.float64], object_names: Sequence[str], reference: FeatureReference
    ) -> NDArray[np.float64]:
        scale = float(reference.metadata.get("rotation_scale_m", self.config.rotation_scale_m))
        fixed = reference.metadata.get("fixed_poses_W", {})
        out = features_of_poses(object_poses, object_names, reference.relations, scale, fixed)
        if out.shape[-1] != reference.reference.shape[1]:
            raise BadInputError(
                f"the reference has {reference.reference.shape[1]} feature columns but its relations give {out.shape[-1]}",
                "use the extractor that made the reference",
            )
        return out


def _is_fixed(task: TaskSpec, name: str) -> bool:
    return any(o.name == name and o.fixed for o in task.scene.objects)


def _aggregate(columns: RelationColumns, positions: F, rotations: F, use: NDArray[np.bool_], scale: float) -> tuple[F, F]:
    """One relation's reference ``(T, n)`` and dispersion ``(T,)`` (m^2) from per-video
    positions ``(K, T, 3)``, rotations ``(K, T, 3, 3)`` and the mask ``(K, T)`` of the videos
    that count at each frame (at least one per frame)."""
    K = positions.shape[0]
    masked = np.where(use[..., None], positions, np.nan)
    median = np.nanmedian(masked, axis=0) if K > 1 else positions[0]
    mean_R = chordal_mean(rotations, use.astype(float)) if K > 1 else rotations[0]
    reference = encode(columns, median, mean_R, scale)
    per_video = encode(columns, positions, rotations, scale)  # (K, T, n)
    squared = np.sum((per_video - reference[None]) ** 2, axis=-1)  # (K, T)
    dispersion = np.sum(np.where(use, squared, 0.0), axis=0) / use.sum(axis=0)
    return reference, dispersion
