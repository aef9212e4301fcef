"""The render-and-compare search against the scene's geometry (``model_fit``) and what it
buys the tracker (a hinged lid followed past edge-on), and re-detection by colour."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from caster_core.geometry import pose_to_matrix
from caster_core.registry import Registry
from caster_core.scene import initial_poses
from caster_core.shapes import GeomPart, object_parts, parts_contain
from caster_core.tasks import resolve_task
from caster_vision.evaluation import scripted_case, track_errors
from caster_vision.specs import RigidFlowConfig
from caster_vision.tracking.model_fit import ColourModel, pose_scores, search_pose, surface_model
from caster_vision.tracking.rigid_flow import RigidFlowTracker, align_depth

MONOCULAR = {"profile": "typical", "depth": "monocular"}


def test_box_samples_lie_on_its_faces_with_outward_normals() -> None:
    size = np.array([0.1, 0.06, 0.02])
    model = surface_model([GeomPart("box", tuple(size))], 0.005, 10_000)
    half = 0.5 * size
    on_face = np.isclose(np.abs(model.points_O), half, atol=1e-9).any(axis=1)
    assert on_face.all() and (np.abs(model.points_O) <= half + 1e-9).all()
    assert np.allclose(np.linalg.norm(model.normals_O, axis=1), 1.0)
    assert (np.einsum("ni,ni->n", model.points_O, model.normals_O) > 0).all()  # outward
    faces = {tuple(n) for n in np.round(model.normals_O, 6)}
    assert len(faces) == 6


def test_a_hollow_cup_is_sampled_over_its_whole_wall_and_never_inside_a_part() -> None:
    task = resolve_task("pour_cup", Registry.discover())
    cup = next(o for o in task.scene.objects if o.name == "cup")
    parts = object_parts(cup)
    model = surface_model(parts, 0.006, 100_000)
    z = model.points_O[:, 2]
    counts, _ = np.histogram(z, bins=6, range=(z.min(), z.max()))
    assert counts.min() > 0.3 * counts.mean(), counts  # not bunched at one height
    outside = model.points_O + 2e-4 * model.normals_O  # a step out of the outer surface leaves every part
    assert parts_contain(parts, outside).mean() < 0.01  # a few seam samples at most


@pytest.fixture(scope="module")
def first_frame():
    case = scripted_case("close_lid", 0, 640, 480, 2, generator_config=MONOCULAR)
    target = "lid"  # a flat plate: its pose shows in depth, unlike a small cube's turn
    obj = next(o for o in case.task.scene.objects if o.name == target)
    obs = case.observation
    mask = obs.segmentation == {n: i for i, n in obs.labels.items()}[target]
    background = obs.segmentation == 0
    a, b = align_depth(case.video.depth[0], obs.depth, background, 20_000, 10)
    depth = cv2.medianBlur((a * case.video.depth[0] + b).astype(np.float32), 5)
    colour = ColourModel.fit(case.video.frames[0], mask)
    probability = colour.probability(case.video.frames[0])
    model = surface_model(object_parts(obj), 0.006, 1500)
    X_WO = initial_poses(case.task.scene)[target]

    def score(poses: np.ndarray) -> np.ndarray:
        return pose_scores(poses, model, depth, probability, obs.depth, obs.intrinsics, obs.X_WC, 0.03)

    return X_WO, score, probability, mask


def _moved(X: np.ndarray, rotvec, shift) -> np.ndarray:
    out = X.copy()
    out[:3, :3] = cv2.Rodrigues(np.asarray(rotvec, float).reshape(3, 1))[0] @ X[:3, :3]
    out[:3, 3] += shift
    return out


def test_the_true_pose_scores_best(first_frame) -> None:
    X_WO, score, probability, mask = first_frame
    assert probability[mask].mean() > 0.8 and probability[~mask].mean() < 0.1
    wrong = [_moved(X_WO, [0, 0, 0], [0.03, 0, 0]), _moved(X_WO, [0, 0, 0], [0, 0, 0.03]),
             _moved(X_WO, [0.35, 0, 0], [0, 0, 0]), _moved(X_WO, [0, 0.35, 0], [0, 0, 0])]
    values = score(np.stack([X_WO, *wrong]))
    assert values[0] > 0.5, values
    assert (values[0] > values[1:] + 0.05).all(), values


def test_search_recovers_a_displaced_pose(first_frame) -> None:
    X_WO, score, _, _ = first_frame
    start = _moved(X_WO, [0.0, 0.5, 0.0], [0.025, -0.015, 0.0])  # 29 deg and 2.9 cm off
    found, value = search_pose([start], score, (0.35, 0.17, 0.087, 0.044), (0.02, 0.01, 0.005, 0.0025))
    assert np.linalg.norm(found[:3, 3] - X_WO[:3, 3]) < 0.015
    angle = np.degrees(np.arccos(np.clip((np.trace(found[:3, :3].T @ X_WO[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 10.0, angle
    assert value > 0.5


def test_a_hinged_lid_is_followed_past_edge_on() -> None:
    """close_lid (seed 0): the lid turns from open (1.75 rad) to shut; flow alone loses it
    when it is seen edge-on and holds it half open; the hinge search follows it shut."""
    case = scripted_case("close_lid", 0, 320, 240, 169, generator_config=MONOCULAR)
    true = case.truth.object_poses[:, case.truth.object_names.index("lid")]

    def final_error_deg(config: RigidFlowConfig) -> float:
        track = RigidFlowTracker(config).track(case.video, case.observation, case.task)["lid"]
        _, rotation = track_errors(track, case.truth, "lid")
        return float(np.degrees(np.median(rotation[-20:])))

    assert np.degrees(np.arccos(pose_to_matrix(true[-1])[2, 2])) < 10  # the truth ends (nearly) shut
    with_search = final_error_deg(RigidFlowConfig())
    flow_only = final_error_deg(RigidFlowConfig(model_search="off"))
    assert with_search < 15.0, with_search
    assert flow_only > 30.0, flow_only


@pytest.mark.slow  # 169 frames at 640 x 480, tracked twice; test_vision's test_a_lost_object_is_found_again covers colour re-detection
def test_an_orange_carried_hidden_in_the_hand_is_found_again_by_its_colour() -> None:
    """plate_orange (seed 1): the hand hides the orange while carrying it; flow and ORB lose
    it, and only its colour finds it again on the plate."""
    case = scripted_case("plate_orange", 1, 640, 480, 169, generator_config=MONOCULAR)

    def final_error_m(config: RigidFlowConfig) -> float:
        track = RigidFlowTracker(config).track(case.video, case.observation, case.task)["orange"]
        position, _ = track_errors(track, case.truth, "orange")
        return float(np.median(position[-10:]))

    assert final_error_m(RigidFlowConfig()) < 0.03
    assert final_error_m(RigidFlowConfig(colour_redetect=False)) > 0.1
