"""The FeatureExtractor ``mimic`` (the PhysWorld-like baseline): one video's target pose.

The features are those of the relation ``(task.targets[0], W, x/y/z/rotation)`` in the layout of
:mod:`caster_features.encoding`: the target's position ``p_WT`` (m) then
``rotation_scale_m * R_WT`` (9 entries, row-major), 12 columns per frame. The reference is that
trajectory of ONE video, every frame, with uniform weights 1; visibility and confidence are not
used (the baseline follows the track as it is).

Mimic follows one video; a pipeline fits it once per video (capability ``single_video``).
Given ``K > 1`` videos, ``fit`` uses the first one only and records ``video_index: 0`` in the
metadata (the contract suite fits on three videos, so ``K > 1`` cannot be an error).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.specs import TaskSpec
from caster_core.types import DIMENSIONS, FeatureReference, ObjectTrack, Relation
from caster_features.caster import require_targets
from caster_features.encoding import encode, features_of_poses, layout_metadata, layout_of, relative_state
from caster_features.specs import MimicFeaturesConfig

__all__ = ["MimicFeatureExtractor"]


class MimicFeatureExtractor:
    """``fit(tracks, task)``: the first video's ``task.targets[0]`` pose in ``W`` per frame,
    ``(T, 12)`` = ``[x, y, z, s R00, s R01, ..., s R22]`` with ``s = rotation_scale_m``, weights
    all 1; metadata ``video_index`` (0), ``num_videos``, ``columns``, ``relation_columns``,
    ``rotation_scale_m``. ``features(object_poses (B, T, M, 7), object_names, reference)`` ->
    ``(B, T, 12)``."""

    def __init__(self, config: MimicFeaturesConfig) -> None:
        self.config = config

    def fit(self, tracks: Sequence[Mapping[str, ObjectTrack]], task: TaskSpec) -> FeatureReference:
        if len(tracks) == 0:
            raise BadInputError("fit needs the tracks of one video, got none", "mimic follows one video; fit it per video")
        relation = Relation(task.targets[0], None, DIMENSIONS)
        video_index = 0
        require_targets(tracks[video_index:video_index + 1], [relation])
        columns = layout_of([relation])
        position, rotation = relative_state(tracks[video_index][relation.target].poses_W, None)
        scale = self.config.rotation_scale_m
        reference = encode(columns[0], position, rotation, scale)
        metadata = layout_metadata(columns, scale) | {"video_index": video_index, "num_videos": len(tracks)}
        return FeatureReference(
            reference=reference, weights=np.ones(reference.shape[0]), relations=(relation,), metadata=metadata
        )

    def features(
        self, object_poses: NDArray[np.float64], object_names: Sequence[str], reference: FeatureReference
    ) -> NDArray[np.float64]:
        scale = float(reference.metadata.get("rotation_scale_m", self.config.rotation_scale_m))
        return features_of_poses(object_poses, object_names, reference.relations, scale)
