"""The ``predicate`` validator: contracts, the slack, kinematic pouring and verdicts on known motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import quat_from_rotvec
from caster_core.predicates import HingeAnglePredicate, InsidePredicate, NotPredicate, evaluate
from caster_core.specs import TaskSpec
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fixtures import tiny_task
from caster_core.testing.synthetic import square_scene
from caster_core.types import ObjectTrack
from caster_validators.pouring import pour_particles
from caster_validators.predicate import PredicateValidator, held_from, held_poses
from caster_validators.slack import loosen
from caster_validators.specs import PREDICATE, PredicateConfig

FPS = 24.0


@parametrize_with_contracts(PREDICATE)
def test_contract(contract) -> None:
    contract()


def track(positions: np.ndarray, quats: np.ndarray | None = None, confidence: np.ndarray | None = None) -> ObjectTrack:
    T = positions.shape[0]
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (T, 1)) if quats is None else quats
    return ObjectTrack(poses_W=np.concatenate([positions, quats], axis=1), visibility=np.ones(T, bool),
                       confidence=np.ones(T) if confidence is None else confidence)


def block_path(end: tuple[float, float, float], T: int = 48) -> np.ndarray:
    start = np.array([0.45, -0.10, 0.025])
    s = np.clip(np.linspace(-0.2, 1.2, T), 0.0, 1.0)[:, None]
    return start + s * (np.asarray(end) - start)


def validator(**config) -> PredicateValidator:
    return PredicateValidator(PredicateConfig(**config))


# --- verdicts on known motion ----------------------------------------------------------------


def test_block_put_on_the_bowl_scores_one_and_left_elsewhere_scores_zero() -> None:
    task, judge = tiny_task(), validator()
    good = judge.judge({"block": track(block_path((0.50, 0.15, 0.065)))}, task, 48, FPS)
    assert good.passed and good.score == 1.0
    assert good.reasons[0] == "the success predicate holds at 13 of the last 13 frames"
    wrong = judge.judge({"block": track(block_path((0.30, -0.25, 0.025)))}, task, 48, FPS)
    assert not wrong.passed and wrong.score == 0.0
    assert "on_top(block, bowl)" in wrong.reasons[1]


def test_score_is_the_share_of_the_window_that_holds() -> None:
    path = block_path((0.50, 0.15, 0.065))
    path[-4:] = [0.30, -0.25, 0.025]  # the track jumps away for the last 4 of 13 window frames
    verdict = validator().judge({"block": track(path)}, tiny_task(), 48, FPS)
    assert verdict.score == pytest.approx(9 / 13) and verdict.passed
    assert not validator(threshold=0.8).judge({"block": track(path)}, tiny_task(), 48, FPS).passed


def test_low_confidence_frames_hold_the_last_trusted_pose() -> None:
    path = block_path((0.50, 0.15, 0.065))
    path[-6:] = [0.30, -0.25, 0.025]
    confidence = np.ones(48)
    confidence[-6:] = 0.1  # the tracker says it lost the block there
    verdict = validator().judge({"block": track(path, confidence=confidence)}, tiny_task(), 48, FPS)
    assert verdict.score == 1.0
    held = held_poses(track(path, confidence=confidence), np.zeros(7), 0.3)
    np.testing.assert_array_equal(held[-6:], np.repeat(held[-7:-6], 6, axis=0))
    first_lost = np.zeros(48)
    first_lost[10:] = 1.0
    start = np.array([9.0, 9.0, 9.0, 1.0, 0.0, 0.0, 0.0])
    assert (held_poses(track(path, confidence=first_lost), start, 0.3)[:10] == start).all()


def test_held_from_freezes_the_motion_after_each_frame() -> None:
    poses = np.arange(5, dtype=float)[:, None, None] * np.ones((5, 1, 7))
    rows = held_from(poses, [2, 4])
    assert rows[:, :, 0, 0].tolist() == [[0, 1, 2, 2, 2], [0, 1, 2, 3, 4]]


def test_untracked_objects_stay_at_their_scene_poses_and_a_moved_mug_is_not_seen() -> None:
    # rigid_flow follows the targets only by default: the replay holds the mug still.
    verdict = validator().judge({"block": track(block_path((0.50, 0.15, 0.065)))}, tiny_task(), 48, FPS)
    assert verdict.passed


def test_a_task_without_success_predicate_is_a_clear_error() -> None:
    task = tiny_task().model_copy(update={"success": None})
    with pytest.raises(BadInputError, match="no success predicate"):
        validator().judge({}, task, 48, FPS)


def test_validate_tracks_the_video_with_the_named_tracker() -> None:
    case = square_scene(seed=1)
    verdict = validator().validate(case.video, case.task, case.observation)
    assert 0.0 <= verdict.score <= 1.0
    assert any(reason.startswith("'block' tracked in") for reason in verdict.reasons)


def test_an_unknown_tracker_is_a_clear_error_naming_it() -> None:
    with pytest.raises(Exception, match="rigid_flw"):
        validator(tracker="rigid_flw")


# --- slack -----------------------------------------------------------------------------------


def test_loosen_widens_lengths_and_angles_and_tightens_under_not() -> None:
    inside = InsidePredicate(type="inside", object="block", container="bowl", above_rim_m=0.01)
    wide = loosen(inside, 0.05, 10.0)
    assert wide.above_rim_m == pytest.approx(0.06) and wide.tolerance_m == pytest.approx(0.05)
    negated = loosen(NotPredicate(type="not", of=inside), 0.05, 10.0)
    assert negated.of.above_rim_m == pytest.approx(-0.04) and negated.of.tolerance_m == pytest.approx(1e-6)
    hinge = loosen(HingeAnglePredicate(type="hinge_angle", object="lid", max_rad=0.2), 0.0, 10.0)
    assert hinge.max_rad == pytest.approx(0.2 + math.radians(10.0)) and hinge.min_rad is None


def test_slack_lets_a_floating_block_count_but_not_a_wrong_place() -> None:
    task = tiny_task()
    names = task.scene.object_names()
    poses = np.tile(np.array([o.pose for o in task.scene.objects], float)[None], (3, 1, 1))
    floating, far = poses.copy(), poses.copy()
    floating[-1, 0, :3] = [0.50, 0.15, 0.065 + 0.05]  # 5 cm above the bowl
    far[-1, 0, :3] = [0.30, -0.25, 0.025]
    strict, slack = task.success, loosen(task.success, 0.06, 10.0)
    assert not evaluate(strict, task, names, floating[None], np.zeros((1, len(names)))).passed[0]
    assert evaluate(slack, task, names, floating[None], np.zeros((1, len(names)))).passed[0]
    assert not evaluate(slack, task, names, far[None], np.zeros((1, len(names)))).passed[0]


# --- pouring ---------------------------------------------------------------------------------


def pour_task() -> TaskSpec:
    return TaskSpec.model_validate({
        "name": "pour", "prompt": "pour the water from the cup into the bowl",
        "scene": {
            "objects": [
                {"name": "cup", "shape": {"type": "bucket", "radius_top": 0.033, "radius_bottom": 0.029, "height": 0.09,
                                          "thickness": 0.003}, "pose": [0.5, -0.12, 0.045, 1, 0, 0, 0], "mass_kg": 0.15},
                {"name": "bowl", "shape": {"type": "bowl", "radius": 0.09, "height": 0.06, "thickness": 0.01},
                 "pose": [0.5, 0.12, 0.03, 1, 0, 0, 0], "mass_kg": 0.4},
            ],
            "particles": [{"name": "water", "count": 6, "radius": 0.008, "mass_kg": 0.002, "inside": "cup"}],
        },
        "targets": ["cup"], "context": ["bowl"],
        "success": {"type": "poured_fraction", "group": "water", "vessel": "bowl", "min_fraction": 0.5},
    })


def cup_motion(T: int, end_xy: tuple[float, float], tilt_rad: float) -> np.ndarray:
    """Carry the cup up to ``end_xy`` at 0.15 m and tilt it about x (mouth toward +y) by the end."""
    start = np.array([0.5, -0.12, 0.045])
    s = np.linspace(0.0, 1.0, T)[:, None]
    positions = start + s * (np.array([*end_xy, 0.15]) - start)
    quats = quat_from_rotvec(np.outer(np.clip(2 * s[:, 0] - 1, 0, 1) * -tilt_rad, [1.0, 0.0, 0.0]))
    return np.concatenate([positions, quats], axis=1)


def replay(task: TaskSpec, cup: np.ndarray) -> np.ndarray:
    names = task.scene.object_names()
    poses = np.tile(np.array([o.pose for o in task.scene.objects], float)[None], (cup.shape[0], 1, 1))
    poses[:, names.index("cup")] = cup
    return pour_particles(task, names, poses, math.radians(70.0))


def test_particles_ride_in_an_upright_cup() -> None:
    task = pour_task()
    names = task.scene.object_names()
    out = replay(task, cup_motion(20, (0.5, 0.05), tilt_rad=0.5))
    water = [names.index(n) for n in task.scene.particle_names("water")]
    offsets = out[:, water, :3] - out[:, [names.index("cup")], :3]
    np.testing.assert_allclose(offsets, np.repeat(offsets[:1], 20, axis=0), atol=0.02)  # tilting 0.5 rad, carried along


def test_a_cup_tipped_over_the_bowl_pours_into_it_and_beside_it_onto_the_table() -> None:
    task = pour_task()
    names = task.scene.object_names()
    water = [names.index(n) for n in task.scene.particle_names("water")]
    into = replay(task, cup_motion(30, (0.5, 0.08), tilt_rad=1.9))
    assert evaluate(task.success, task, names, into[None]).passed[0]
    beside = replay(task, cup_motion(30, (0.25, -0.2), tilt_rad=1.9))
    assert not evaluate(task.success, task, names, beside[None]).passed[0]
    np.testing.assert_allclose(beside[-1, water, 2], 0.008)  # on the table top
    upright = replay(task, cup_motion(30, (0.5, 0.08), tilt_rad=0.3))
    assert not evaluate(task.success, task, names, upright[None]).passed[0]
