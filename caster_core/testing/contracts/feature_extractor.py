"""Checks for FeatureExtractors, on tracks of synthetic lifted paths made in code.

Each "video" is the tiny task's block moving to the bowl along
:func:`caster_core.testing.synthetic.task_path` for its seed; the other objects stay put.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from caster_core.plugin import Kind
from caster_core.specs import TaskSpec
from caster_core.testing.contracts.base import (
    CheckContext,
    contract,
    expect_clear_error,
    require,
)
from caster_core.testing.fixtures import tiny_task
from caster_core.testing.synthetic import path_track, poses_over_time, task_path
from caster_core.types import FeatureReference, ObjectTrack, Relation

NUM_FRAMES = 20
SEEDS = (0, 1, 2)


def _tracks(task: TaskSpec, seeds: Sequence[int]) -> list[Mapping[str, ObjectTrack]]:
    target = task.targets[0]
    quat = next(o.pose for o in task.scene.objects if o.name == target)[3:]
    return [{target: path_track(task_path(task, NUM_FRAMES, seed), quat)} for seed in seeds]


def _poses(task: TaskSpec, tracks: Sequence[Mapping[str, ObjectTrack]]) -> tuple[tuple[str, ...], np.ndarray]:
    """Object names and poses ``(B, T, M, 7)``, one row per video."""
    rows = [poses_over_time(task.scene, video, NUM_FRAMES) for video in tracks]
    return rows[0][0], np.stack([poses for _, poses in rows])


@contract(Kind.FEATURE_EXTRACTOR)
def fit_shapes(ctx: CheckContext) -> None:
    """fit on K videos gives a FeatureReference (T, k) with weights (T,) >= 0 and relations
    over scene objects; features of (B, T, M, 7) poses are (B, T, k)."""
    task = tiny_task()
    tracks = _tracks(task, SEEDS)
    extractor = ctx.build()
    reference = extractor.fit(tracks, task)
    require(isinstance(reference, FeatureReference), f"fit returned a {type(reference).__name__}, not a FeatureReference")
    T, k = reference.reference.shape
    require(T == NUM_FRAMES and k >= 1, f"reference is {reference.reference.shape}, expected ({NUM_FRAMES}, k >= 1)")
    require(bool(np.all(reference.weights >= 0)), "weights must be >= 0")
    require(float(reference.weights.sum()) > 0, "weights are all zero")
    names = set(task.scene.object_names())
    require(len(reference.relations) >= 1, "the reference names no relation")
    for relation in reference.relations:
        require(isinstance(relation, Relation), f"relations hold a {type(relation).__name__}, not a Relation")
        require(relation.target in names and (relation.context is None or relation.context in names),
                f"relation {relation} names objects outside the scene {sorted(names)}")
    object_names, poses = _poses(task, tracks)
    features = np.asarray(extractor.features(poses, object_names, reference))
    require(features.shape == (len(SEEDS), NUM_FRAMES, k), f"features are {features.shape}, expected {(len(SEEDS), NUM_FRAMES, k)}")
    require(bool(np.all(np.isfinite(features))), "features of finite poses are not finite")


@contract(Kind.FEATURE_EXTRACTOR)
def reference_has_zero_cost(ctx: CheckContext) -> None:
    """Fit on one video, the features of that video's own poses reproduce the reference."""
    task = tiny_task()
    tracks = _tracks(task, SEEDS[:1])
    extractor = ctx.build()
    reference = extractor.fit(tracks, task)
    object_names, poses = _poses(task, tracks)
    features = np.asarray(extractor.features(poses, object_names, reference))[0]
    require(features.shape == reference.reference.shape, f"features are {features.shape}, the reference {reference.reference.shape}")
    error = np.abs(features - reference.reference).max(axis=1)
    worst = int(np.argmax(error))
    require(error[worst] <= 1e-6, f"features differ from the reference by {error[worst]:.3g} at frame {worst}")


@contract(Kind.FEATURE_EXTRACTOR)
def batch_rows_independent(ctx: CheckContext) -> None:
    """Features of a batch equal the features of each row alone."""
    task = tiny_task()
    tracks = _tracks(task, SEEDS)
    extractor = ctx.build()
    reference = extractor.fit(tracks, task)
    object_names, poses = _poses(task, tracks)
    batch = np.asarray(extractor.features(poses, object_names, reference))
    for b in range(poses.shape[0]):
        alone = np.asarray(extractor.features(poses[b:b + 1], object_names, reference))[0]
        require(np.allclose(batch[b], alone, rtol=0, atol=1e-12), f"row {b} differs between the batch and alone")


@contract(Kind.FEATURE_EXTRACTOR)
def deterministic(ctx: CheckContext) -> None:
    """Fitting the same tracks twice, or on a fresh instance, gives the same reference."""
    task = tiny_task()
    tracks = _tracks(task, SEEDS)
    first, second = ctx.build(), ctx.build()
    a = first.fit(tracks, task)
    for other, label in ((first.fit(tracks, task), "two calls"), (second.fit(tracks, task), "a fresh instance")):
        same = np.array_equal(a.reference, other.reference) and np.array_equal(a.weights, other.weights)
        require(same and a.relations == other.relations, f"{label} gave a different reference")


@contract(Kind.FEATURE_EXTRACTOR)
def bad_input_is_a_clear_error(ctx: CheckContext) -> None:
    """fit on no videos, and features of poses that lack the relation's objects, raise an
    error (a caster error or ValueError) naming the problem."""
    task = tiny_task()
    tracks = _tracks(task, SEEDS[:1])
    extractor = ctx.build()
    expect_clear_error(lambda: extractor.fit([], task), "fit([])")
    reference = extractor.fit(tracks, task)
    object_names, poses = _poses(task, tracks)
    target = reference.relations[0].target
    keep = [i for i, name in enumerate(object_names) if name != target]
    expect_clear_error(
        lambda: extractor.features(poses[:, :, keep], [object_names[i] for i in keep], reference),
        f"features without '{target}'", target,
    )
