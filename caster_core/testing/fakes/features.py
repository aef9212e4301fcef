"""A fake FeatureExtractor: the first relation's relative position, median over videos."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.errors import BadInputError
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig, TaskSpec
from caster_core.testing.fakes.tasks import relations_of
from caster_core.types import FeatureReference, ObjectTrack, Relation

AXES = ("x", "y", "z")


class FakeFeatureExtractorConfig(PluginConfig):
    aggregate: Literal["median", "mean"] = Field(
        default="median", description="How the per-time reference combines the videos."
    )


def _axes(relation: Relation) -> list[int]:
    axes = [i for i, name in enumerate(AXES) if name in relation.dimensions]
    if not axes:
        raise BadInputError(f"relation {relation.target}->{relation.context} has no x, y or z dimension to compare")
    return axes


class FakeFeatureExtractor:
    """Features of the task's first relation (:func:`~caster_core.testing.fakes.tasks.relations_of`):
    the target's position minus the context's (0 for the world frame), in ``W`` axes, metres,
    only along the relation's x/y/z dimensions, so ``k`` <= 3 in x, y, z order.

    ``fit`` takes the per-time median (or mean, per ``aggregate``) over the ``K`` videos of
    equal length ``T``; the context's position is its track when tracked, else its scene
    position. Weights are uniform (1). ``features`` reads both objects from the given poses.
    """

    def __init__(self, config: FakeFeatureExtractorConfig) -> None:
        self.config = config

    def fit(self, tracks: Sequence[Mapping[str, ObjectTrack]], task: TaskSpec) -> FeatureReference:
        if len(tracks) == 0:
            raise BadInputError("fit needs the tracks of at least one video, got none")
        relation = relations_of(task)[0]
        axes = _axes(relation)
        scene = {o.name: np.asarray(o.pose[:3], float) for o in task.scene.objects}
        values: list[NDArray[np.float64]] = []
        for k, video in enumerate(tracks):
            if relation.target not in video:
                raise BadInputError(f"video {k} has no track of '{relation.target}' (tracks: {sorted(video)})")
            target = video[relation.target].poses_W[:, :3]
            if relation.context is None:
                context: NDArray[np.float64] = np.zeros(3)
            elif relation.context in video:
                context = video[relation.context].poses_W[:, :3]
            else:
                context = scene[relation.context]
            if values and target.shape[0] != values[0].shape[0]:
                raise BadInputError(f"video {k} has {target.shape[0]} frames, video 0 has {values[0].shape[0]}")
            values.append((target - context)[:, axes])
        stacked = np.stack(values)
        reference = np.median(stacked, axis=0) if self.config.aggregate == "median" else stacked.mean(axis=0)
        layout = [f"{relation.target}-{relation.context or 'W'}.{AXES[i]}" for i in axes]
        return FeatureReference(
            reference=reference,
            weights=np.ones(reference.shape[0]),
            relations=(relation,),
            metadata={"layout": layout, "num_videos": len(tracks)},
        )

    def features(
        self, object_poses: NDArray[np.float64], object_names: Sequence[str], reference: FeatureReference
    ) -> NDArray[np.float64]:
        poses = np.asarray(object_poses, float)
        names = list(object_names)
        if poses.ndim != 4 or poses.shape[-1] != 7 or poses.shape[2] != len(names):
            raise BadInputError(f"object_poses must be (B, T, {len(names)}, 7) for {len(names)} names, got {poses.shape}")
        relation = reference.relations[0]
        wanted = [relation.target] + ([relation.context] if relation.context else [])
        missing = [name for name in wanted if name not in names]
        if missing:
            raise BadInputError(f"object_names lack {missing}, which the reference's relation needs (got {names})")
        target = poses[:, :, names.index(relation.target), :3]
        context = poses[:, :, names.index(relation.context), :3] if relation.context else np.zeros(3)
        return (target - context)[..., _axes(relation)]


FAKE_FEATURE_EXTRACTOR = PluginSpec(
    kind=Kind.FEATURE_EXTRACTOR,
    name="fake_features",
    factory=FakeFeatureExtractor,
    config=FakeFeatureExtractorConfig,
    summary="Test fake: the first relation's relative position, median over videos, uniform weights.",
)
