"""caster_core.skill_data: effect labels of a hinged entity (a door turns about its hinge)."""

from __future__ import annotations

import numpy as np

from caster_core.geometry import matrix_to_quat, quat_angle
from caster_core.skill_data import _held_span, _swept_angle, _turned, fit_hinge

AXIS = np.array([0.0, 0.0, 1.0])
HINGE = np.array([0.5, 0.2, 0.0])


def _door_face(n: int = 400, seed: int = 0) -> np.ndarray:
    """Points on a 0.3 x 0.4 m face beside the hinge (x from the hinge, z up)."""
    rng = np.random.default_rng(seed)
    return HINGE + np.stack([rng.uniform(0.02, 0.32, n), np.zeros(n), rng.uniform(0.05, 0.45, n)], axis=1)


def test_the_swept_angle_is_signed_about_the_axis() -> None:
    assert np.isclose(_swept_angle(AXIS, HINGE, HINGE + [0.3, 0.0, 0.1], HINGE + [0.0, 0.3, 0.7]), np.pi / 2)
    assert np.isclose(_swept_angle(AXIS, HINGE, HINGE + [0.3, 0.0, 0.0], HINGE + [0.0, -0.3, 0.0]), -np.pi / 2)


def test_the_held_span_is_where_the_gripper_is_closed() -> None:
    gripper = np.array([0.0, 0.0, 0.6, 1.0, 1.0, 0.2, 0.0, 0.0])
    assert _held_span(gripper, 0, 7) == (2, 5)
    assert _held_span(gripper, 3, 4) == (3, 4)  # closed to the end
    assert _held_span(np.zeros(8), 0, 7) is None


def test_a_door_turned_60_deg_is_labelled_by_its_hinge() -> None:
    start = _door_face()
    truth = _turned(np.eye(4), AXIS, np.radians(60.0), HINGE)
    end = _door_face(seed=1) @ truth[:3, :3].T + truth[:3, 3]  # other samples of the same face
    for guess_deg in (60.0, 50.0, 72.0):  # the hand's sweep, right or a few degrees off
        motion, residual = fit_hinge(start, end, AXIS, HINGE, np.radians(guess_deg))
        error = np.degrees(quat_angle(matrix_to_quat(motion[:3, :3]), matrix_to_quat(truth[:3, :3])))
        assert error <= 2.0 and residual < 0.02, (guess_deg, error, residual)
        assert np.allclose(motion[:3, :3] @ HINGE + motion[:3, 3], HINGE)  # it turns about the hinge
    unseen, nan = fit_hinge(start[:5], end, AXIS, HINGE, np.radians(55.0))
    assert np.isnan(nan) and np.allclose(unseen, _turned(np.eye(4), AXIS, np.radians(55.0), HINGE))
