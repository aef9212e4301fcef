"""caster, mimic and task on hand-made tracks: the aggregation math (median, rotation mean,
weights, visibility), the layout, weighted_cost, and clear errors."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest

from caster_core.errors import BadInputError, ConfigError, UnknownPluginError
from caster_core.geometry import quat_from_rotvec, quat_to_matrix
from caster_core.specs import RelationSpec, TaskSpec
from caster_core.testing.fixtures import tiny_task
from caster_core.testing.synthetic import poses_over_time
from caster_core.types import FeatureReference, ObjectTrack, Relation
from caster_features import weighted_cost
from caster_features.caster import CasterFeatureExtractor
from caster_features.encoding import chordal_mean, layout_of
from caster_features.mimic import MimicFeatureExtractor
from caster_features.relations import TaskRelationProposer
from caster_features.specs import CASTER, MIMIC, TASK, CasterFeaturesConfig

T = 10
BOWL = np.array([0.50, 0.15, 0.02])
"""The tiny task's bowl position (m, W)."""


def task_with(*relations: RelationSpec) -> TaskSpec:
    return tiny_task().model_copy(update={"relations": tuple(relations)})


def track(positions: np.ndarray, quats: np.ndarray | Sequence[float] = (1.0, 0.0, 0.0, 0.0),
          visible: np.ndarray | None = None, confidence: np.ndarray | None = None) -> ObjectTrack:
    positions = np.broadcast_to(np.asarray(positions, float), (T, 3))
    quats = np.broadcast_to(np.asarray(quats, float), (T, 4))
    return ObjectTrack(
        poses_W=np.concatenate([positions, quats], axis=1),
        visibility=np.ones(T, bool) if visible is None else visible,
        confidence=np.ones(T) if confidence is None else confidence,
    )


def caster(**config) -> CasterFeatureExtractor:
    return CASTER.create(config)


XYZ = RelationSpec(target="block", context="bowl", dimensions=("x", "y", "z"))
ROT_W = RelationSpec(target="block", context=None, dimensions=("rotation",))


# --- aggregation ------------------------------------------------------------------------------


def test_median_position_ignores_an_outlier_video() -> None:
    offsets = [0.00, 0.01, 1.00]  # the third video is an outlier in x
    tracks = [{"block": track(BOWL + [dx, 0.02, 0.05])} for dx in offsets]
    reference = caster().fit(tracks, task_with(XYZ))
    assert reference.reference.shape == (T, 3)
    np.testing.assert_allclose(reference.reference, np.tile([0.01, 0.02, 0.05], (T, 1)), atol=1e-15)


def test_rotation_mean_about_a_common_axis() -> None:
    z = np.array([0.0, 0.0, 1.0])
    for degrees, expected in (([-20.0, 20.0], 0.0), ([10.0, 20.0, 30.0], 20.0)):
        quats = [quat_from_rotvec(np.deg2rad(d) * z) for d in degrees]
        tracks = [{"block": track(BOWL, q)} for q in quats]
        reference = caster(rotation_scale_m=0.1).fit(tracks, task_with(ROT_W))
        R = reference.reference.reshape(T, 3, 3) / 0.1
        want = quat_to_matrix(quat_from_rotvec(np.deg2rad(expected) * z))
        np.testing.assert_allclose(R, np.broadcast_to(want, (T, 3, 3)), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_chordal_mean_is_a_proper_rotation() -> None:
    rng = np.random.default_rng(0)
    R = quat_to_matrix(quat_from_rotvec(rng.normal(scale=1.0, size=(5, 3))))
    mean = chordal_mean(R)
    np.testing.assert_allclose(mean @ mean.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(mean) == pytest.approx(1.0, abs=1e-12)
    # It minimises the summed squared chordal distance: no nearby rotation does better.
    cost = np.sum((R - mean) ** 2)
    for _ in range(20):
        other = quat_to_matrix(quat_from_rotvec(rng.normal(scale=0.05, size=3))) @ mean
        assert np.sum((R - other) ** 2) > cost


def test_identical_videos_have_all_weights_one() -> None:
    path = BOWL + np.linspace(-0.2, 0.0, T)[:, None] * [1.0, 0.5, 0.0]
    q = quat_from_rotvec([0.0, 0.3, 0.2])
    relations = (RelationSpec(target="block", context="bowl"),)  # all dimensions
    reference = caster().fit([{"block": track(path, q)}] * 3, task_with(*relations))
    assert np.all(reference.weights == 1.0)
    single = caster().fit([{"block": track(path, q)}], task_with(*relations))
    assert np.all(single.weights == 1.0)


def test_weight_where_videos_disagree_is_the_documented_exp_value() -> None:
    a = np.tile(BOWL + [0.1, 0.0, 0.0], (T, 1))
    b = a.copy()
    b[3, 0] += 0.1  # the videos disagree by 10 cm in x at frame 3 only
    reference = caster(temperature_m2=0.0025).fit([{"block": track(a)}, {"block": track(b)}], task_with(XYZ))
    # median of two = their midpoint; d_3 = mean of (0.05 m)^2 over the two videos = 0.0025 m^2
    assert reference.reference[3, 0] == pytest.approx(0.15, abs=1e-15)
    assert reference.metadata["dispersion_m2"][3] == pytest.approx(0.0025, rel=1e-12)
    assert reference.weights[3] == pytest.approx(np.exp(-1.0), rel=1e-12)
    assert np.all(np.delete(reference.weights, 3) == 1.0)
    # Half the temperature squares the weight.
    colder = caster(temperature_m2=0.00125).fit([{"block": track(a)}, {"block": track(b)}], task_with(XYZ))
    assert colder.weights[3] == pytest.approx(np.exp(-2.0), rel=1e-12)


def test_rotation_disagreement_counts_in_metres() -> None:
    z = np.array([0.0, 0.0, 1.0])
    theta = np.deg2rad(30.0)
    tracks = [{"block": track(BOWL, quat_from_rotvec(s * 0.5 * theta * z))} for s in (-1.0, 1.0)]
    scale = 0.05
    reference = caster(rotation_scale_m=scale).fit(tracks, task_with(ROT_W))
    # each video is theta / 2 from the mean (identity): ||R - I||_F^2 = 8 sin^2(theta / 4)
    expected_d = scale**2 * 8.0 * np.sin(theta / 4.0) ** 2
    np.testing.assert_allclose(reference.metadata["dispersion_m2"], expected_d, rtol=1e-12)
    np.testing.assert_allclose(reference.weights, np.exp(-expected_d / 0.0025), rtol=1e-12)


def test_invisible_and_unconfident_frames_are_left_out() -> None:
    good = [BOWL + [0.00, 0.0, 0.1], BOWL + [0.02, 0.0, 0.1]]
    wild = np.tile(BOWL + [5.0, 5.0, 5.0], (T, 1))
    visible = np.ones(T, bool)
    visible[2:5] = False
    confidence = np.ones(T)
    confidence[6] = 0.2
    tracks = [{"block": track(p)} for p in good] + [{"block": track(wild, visible=visible, confidence=confidence)}]
    reference = caster(min_confidence=0.5).fit(tracks, task_with(XYZ))
    excluded = [2, 3, 4, 6]
    np.testing.assert_allclose(reference.reference[excluded], np.tile([0.01, 0.0, 0.1], (4, 1)), atol=1e-15)
    assert np.all(reference.weights[excluded] == pytest.approx(np.exp(-0.0001 / 0.0025), rel=1e-12))
    # Elsewhere the wild video is the third of three: the median is still the middle one.
    np.testing.assert_allclose(reference.reference[0], [0.02, 0.0, 0.1], atol=1e-15)
    assert reference.metadata["usable_videos"][0] == [3, 3, 2, 2, 2, 3, 2, 3, 3, 3]
    assert reference.metadata["fallback_frames"] == [[]]
    # A lower threshold lets frame 6 of the wild video count again.
    loose = caster(min_confidence=0.1).fit(tracks, task_with(XYZ))
    assert loose.metadata["usable_videos"][0][6] == 3


def test_frames_no_video_sees_fall_back_to_every_video() -> None:
    visible = np.ones(T, bool)
    visible[7] = False
    tracks = [{"block": track(BOWL + [dx, 0.0, 0.0], visible=visible)} for dx in (0.0, 0.01, 0.03)]
    reference = caster().fit(tracks, task_with(XYZ))
    assert reference.metadata["fallback_frames"] == [[7]]
    assert reference.reference[7, 0] == pytest.approx(0.01, abs=1e-15)
    assert np.all(np.isfinite(reference.reference))


def test_tracked_context_moves_the_relation() -> None:
    bowl_path = BOWL + np.linspace(0.0, 0.1, T)[:, None] * [1.0, 0.0, 0.0]
    tracks = [{"block": track(BOWL + [0.0, 0.0, 0.2]), "bowl": track(bowl_path)}]
    reference = caster().fit(tracks, task_with(XYZ))
    np.testing.assert_allclose(reference.reference[:, 0], -np.linspace(0.0, 0.1, T), atol=1e-15)


def test_relative_rotation_is_R_WC_transpose_R_WT() -> None:
    q_WC = quat_from_rotvec([0.0, 0.0, 0.7])
    q_WT = quat_from_rotvec([0.2, -0.1, 0.4])
    tracks = [{"block": track(BOWL, q_WT), "bowl": track(BOWL, q_WC)}]
    relation = RelationSpec(target="block", context="bowl", dimensions=("rotation",))
    reference = caster(rotation_scale_m=1.0).fit(tracks, task_with(relation))
    R_CT = quat_to_matrix(q_WC).T @ quat_to_matrix(q_WT)
    np.testing.assert_allclose(reference.reference.reshape(T, 3, 3), np.broadcast_to(R_CT, (T, 3, 3)), atol=1e-12)


def test_underflowing_weights_are_rescaled_not_zero() -> None:
    tracks = [{"block": track(BOWL + [dx, 0.0, 0.0])} for dx in (0.0, 1.0)]
    reference = caster(temperature_m2=1e-6).fit(tracks, task_with(XYZ))
    assert reference.metadata["weights_rescaled"] is True
    np.testing.assert_array_equal(reference.weights, np.ones(T))


# --- layout and features ----------------------------------------------------------------------


def _multi_video_tracks() -> list[dict[str, ObjectTrack]]:
    rng = np.random.default_rng(3)
    out = []
    for _ in range(3):
        path = BOWL + np.linspace(-0.2, 0.0, T)[:, None] * [1.0, 0.3, 0.0] + rng.normal(scale=0.01, size=(T, 3))
        quats = quat_from_rotvec(rng.normal(scale=0.2, size=(T, 3)))
        bowl = track(BOWL + rng.normal(scale=0.005, size=(T, 3)), quat_from_rotvec(rng.normal(scale=0.1, size=(T, 3))))
        mug = track(np.array([0.65, 0.0, 0.05]) + rng.normal(scale=0.01, size=(T, 3)), quat_from_rotvec(rng.normal(scale=0.3, size=(T, 3))))
        out.append({"block": track(path, quats), "bowl": bowl, "mug": mug})
    return out


def test_features_of_one_videos_poses_reproduce_the_reference() -> None:
    task = task_with(
        RelationSpec(target="block", context="bowl"),
        RelationSpec(target="block", context=None, dimensions=("z",)),
        RelationSpec(target="mug", context="bowl", dimensions=("y", "rotation")),
    )
    video = _multi_video_tracks()[0]
    extractor = caster()
    reference = extractor.fit([video], task)
    assert reference.reference.shape == (T, 12 + 1 + 10)
    names, poses = poses_over_time(task.scene, video, T)
    features = extractor.features(poses[None], names, reference)
    np.testing.assert_allclose(features[0], reference.reference, atol=1e-12)
    assert weighted_cost(features, reference)[0] == pytest.approx(0.0, abs=1e-12)


def test_layout_metadata_names_every_column_and_is_json() -> None:
    task = task_with(
        RelationSpec(target="block", context="bowl", dimensions=("z", "x", "rotation")),
        RelationSpec(target="mug", context=None, dimensions=("y",)),
    )
    reference = caster().fit(_multi_video_tracks(), task)
    meta = reference.metadata
    json.dumps(dict(meta))
    rot = [f"block-bowl.R{i}{j}" for i in range(3) for j in range(3)]
    assert meta["columns"] == ["block-bowl.x", "block-bowl.z", *rot, "mug-W.y"]
    assert meta["relation_columns"] == [
        {"target": "block", "context": "bowl", "dimensions": ["z", "x", "rotation"], "start": 0, "stop": 11},
        {"target": "mug", "context": None, "dimensions": ["y"], "start": 11, "stop": 12},
    ]
    assert meta["rotation_scale_m"] == 0.05 and meta["num_videos"] == 3
    assert reference.relations == (Relation("block", "bowl", ("z", "x", "rotation")), Relation("mug", None, ("y",)))


def test_rotation_feature_distance_grows_with_the_angle() -> None:
    relation = Relation("block", None, ("rotation",))
    reference = FeatureReference(np.zeros((1, 9)), np.ones(1), (relation,), {"rotation_scale_m": 0.05})
    angles = np.deg2rad([0.0, 10.0, 45.0, 90.0, 135.0, 179.0])
    poses = np.zeros((len(angles), 1, 1, 7))
    poses[:, 0, 0, 3:] = quat_from_rotvec(angles[:, None] * np.array([0.3, -0.4, 0.866]) / np.linalg.norm([0.3, -0.4, 0.866]))
    f = caster().features(poses, ["block"], reference)[:, 0]
    distance = np.linalg.norm(f - f[0], axis=-1)
    np.testing.assert_allclose(distance, 0.05 * 2.0 * np.sqrt(2.0) * np.sin(angles / 2.0), atol=1e-12)
    assert np.all(np.diff(distance) > 0)


def test_weighted_cost_hand_computed() -> None:
    reference = FeatureReference(np.zeros((3, 2)), np.array([1.0, 0.5, 0.0]), (Relation("block", None, ("x", "y")),))
    features = np.zeros((2, 3, 2))
    features[0] = [[3.0, 4.0], [0.0, 2.0], [100.0, 0.0]]  # distances 5, 2, 100
    features[1, 1] = [0.6, 0.8]  # distance 1 at the half-weight frame
    cost = weighted_cost(features, reference)
    np.testing.assert_allclose(cost, [(5.0 * 1.0 + 2.0 * 0.5 + 100.0 * 0.0) / 1.5, 0.5 / 1.5], rtol=1e-15)
    with pytest.raises(BadInputError, match=r"\(B, 3, 2\)"):
        weighted_cost(features[:, :2], reference)
    zero = FeatureReference(np.zeros((3, 2)), np.zeros(3), reference.relations)
    with pytest.raises(BadInputError, match="all zero"):
        weighted_cost(features, zero)


def test_weighted_cost_ranks_rollouts_by_weighted_distance() -> None:
    tracks = _multi_video_tracks()
    task = task_with(RelationSpec(target="block", context="bowl"))
    extractor = caster()
    reference = extractor.fit(tracks, task)
    names, poses = poses_over_time(task.scene, tracks[0], T)
    shifted = poses.copy()
    shifted[:, names.index("block"), 0] += 0.05
    cost = weighted_cost(extractor.features(np.stack([poses, shifted]), names, reference), reference)
    assert cost[1] > cost[0]


# --- errors -----------------------------------------------------------------------------------


def test_clear_errors_of_fit() -> None:
    extractor = caster()
    task = task_with(XYZ)
    with pytest.raises(BadInputError, match="at least one video"):
        extractor.fit([], task)
    with pytest.raises(BadInputError, match="video 1 has no track of 'block'"):
        extractor.fit([{"block": track(BOWL)}, {"mug": track(BOWL)}], task)
    short = ObjectTrack(np.tile([0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (T - 2, 1)), np.ones(T - 2, bool), np.ones(T - 2))
    with pytest.raises(BadInputError, match="different lengths: video 1 'block' has 8 frames"):
        extractor.fit([{"block": track(BOWL)}, {"block": short}], task)
    with pytest.raises(BadInputError, match="'bowl' has 8 frames"):
        extractor.fit([{"block": track(BOWL), "bowl": short}], task)


def test_features_name_the_missing_object() -> None:
    task = task_with(XYZ)
    extractor = caster()
    reference = extractor.fit([{"block": track(BOWL)}], task)
    names, poses = poses_over_time(task.scene, {"block": track(BOWL)}, T)
    keep = [i for i, n in enumerate(names) if n != "bowl"]
    with pytest.raises(BadInputError, match="lack 'bowl'"):
        extractor.features(poses[None][:, :, keep], [names[i] for i in keep], reference)
    with pytest.raises(BadInputError, match=r"\(B, T, 3, 7\)"):
        extractor.features(poses, names, reference)


def test_a_fixed_context_missing_from_rollouts_is_held_at_its_scene_pose() -> None:
    task = task_with(XYZ)
    objects = tuple(o.model_copy(update={"fixed": True}) if o.name == "bowl" else o for o in task.scene.objects)
    task = task.model_copy(update={"scene": task.scene.model_copy(update={"objects": objects})})
    extractor = caster()
    reference = extractor.fit([{"block": track(BOWL + [0.1, 0.0, 0.0])}], task)
    assert reference.metadata["fixed_poses_W"] == {"bowl": [0.5, 0.15, 0.02, 1.0, 0.0, 0.0, 0.0]}
    poses = np.zeros((1, T, 1, 7))
    poses[..., :3] = BOWL + [0.1, 0.0, 0.0]
    poses[..., 3] = 1.0
    np.testing.assert_allclose(extractor.features(poses, ["block"], reference)[0], reference.reference, atol=1e-15)


def test_relations_come_from_the_named_proposer() -> None:
    task = task_with()  # no relations: the proposer's default applies
    reference = caster(relation_proposer_config={"default_dimensions": ["z"]}).fit([{"block": track(BOWL)}], task)
    assert reference.relations == (Relation("block", "bowl", ("z",)),)
    with pytest.raises(UnknownPluginError, match="no_such_proposer"):
        caster(relation_proposer="no_such_proposer").fit([{"block": track(BOWL)}], task)


def test_config_rejects_bad_values() -> None:
    for bad in ({"temperature_m2": 0.0}, {"rotation_scale_m": -1.0}, {"min_confidence": 1.5}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            CASTER.validate_config(bad)
    assert CasterFeaturesConfig().temperature_m2 == 0.0025


# --- mimic ------------------------------------------------------------------------------------


def test_mimic_follows_the_first_video_with_uniform_weights() -> None:
    tracks = _multi_video_tracks()
    task = tiny_task()
    extractor = MimicFeatureExtractor(MIMIC.validate_config({"rotation_scale_m": 0.1}))
    reference = extractor.fit(tracks, task)
    assert "single_video" in MIMIC.capabilities
    assert reference.metadata["video_index"] == 0 and reference.metadata["num_videos"] == 3
    assert reference.relations == (Relation("block", None, ("x", "y", "z", "rotation")),)
    poses = tracks[0]["block"].poses_W
    expected = np.concatenate([poses[:, :3], 0.1 * quat_to_matrix(poses[:, 3:]).reshape(T, 9)], axis=1)
    np.testing.assert_allclose(reference.reference, expected, atol=1e-15)
    np.testing.assert_array_equal(reference.weights, np.ones(T))
    assert np.array_equal(extractor.fit(tracks[:1], task).reference, reference.reference)
    names, all_poses = poses_over_time(task.scene, tracks[0], T)
    np.testing.assert_allclose(extractor.features(all_poses[None], names, reference)[0], reference.reference, atol=1e-12)


def test_mimic_clear_errors() -> None:
    extractor = MIMIC.create()
    with pytest.raises(BadInputError, match="one video, got none") as error:
        extractor.fit([], tiny_task())
    assert "fit it per video" in error.value.hint
    with pytest.raises(BadInputError, match="video 0 has no track of 'block'"):
        extractor.fit([{"bowl": track(BOWL)}], tiny_task())


# --- task relations ---------------------------------------------------------------------------


def test_task_proposer_reads_the_task_and_defaults_per_target() -> None:
    proposer = TaskRelationProposer(TASK.validate_config(None))
    task = task_with(XYZ, ROT_W)
    assert proposer.propose(task) == (Relation("block", "bowl", ("x", "y", "z")), Relation("block", None, ("rotation",)))
    two_targets = task_with().model_copy(update={"targets": ("block", "mug")})
    all_dims = ("x", "y", "z", "rotation")
    assert proposer.propose(two_targets) == (Relation("block", "bowl", all_dims), Relation("mug", "bowl", all_dims))
    no_context = task_with().model_copy(update={"context": ()})
    assert proposer.propose(no_context) == (Relation("block", None, all_dims),)
    assert TASK.create({"default_dimensions": ["x", "y"]}).propose(no_context) == (Relation("block", None, ("x", "y")),)
    with pytest.raises(ConfigError, match="default_dimensions"):
        TASK.validate_config({"default_dimensions": ["x", "x"]})


def test_layout_of_orders_columns() -> None:
    columns = layout_of([Relation("a", "b", ("rotation", "y")), Relation("c", None, ("z", "x"))])
    assert [(c.start, c.stop, c.axes, c.rotation) for c in columns] == [(0, 10, (1,), True), (10, 12, (0, 2), False)]
