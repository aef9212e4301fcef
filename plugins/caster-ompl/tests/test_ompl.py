"""``ompl``: the contract suite, the straight line first, a box of points, budgets and steps."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.collision import CollisionWorld, robot_spheres
from caster_core.errors import ConfigError
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.contracts.transit_planner import detour_request, straight_request
from caster_core.transit import TransitRequest
from caster_ompl.rrt_connect import OMPLTransitPlanner
from caster_ompl.specs import OMPL, OMPLConfig


@parametrize_with_contracts(OMPL)
def test_ompl_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def box_request() -> TransitRequest:
    """The benchmark's transit: joint 1 from -1.2 to +1.2, hand low, a box of points in front."""
    posture = np.array([0.0, 0.4, 0.0, -1.9, 0.0, 2.3, 0.785])
    q_from, q_to = posture.copy(), posture.copy()
    q_from[0], q_to[0] = -1.2, 1.2
    axes = [np.linspace(-s / 2, s / 2, int(round(s / 0.02)) + 1) for s in (0.24, 0.24, 0.5)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    surface = grid[np.any(np.isclose(np.abs(grid), [0.12, 0.12, 0.25]), axis=1)] + [0.5, 0.0, 0.25]
    return TransitRequest(q_from, q_to, CollisionWorld("panda", np.eye(4), surface, table_z=0.0))


def test_a_free_straight_line_comes_back_as_two_rows_at_the_speed_fraction() -> None:
    request = straight_request()
    (path,) = OMPLTransitPlanner(OMPLConfig(speed_fraction=0.25)).plan([request], 0)
    assert path is not None and len(path.q) == 2
    limits = robot_spheres("panda").kinematics.velocity_limits
    fastest = float(np.max(np.abs(path.q[1] - path.q[0]) / limits))
    assert path.duration_s == pytest.approx(fastest / 0.25)


def test_around_a_box_of_points() -> None:
    request = box_request()
    assert not request.world.path_free(np.stack([request.q_from, request.q_to]))
    planner = OMPLTransitPlanner()
    paths = planner.plan([request, request], 3)
    for path in paths:
        assert path is not None and len(path.q) > 2
        assert request.world.path_free(path.q)
        np.testing.assert_array_equal(path.q[0], request.q_from)
        np.testing.assert_array_equal(path.q[-1], request.q_to)
    # a request's answer depends on the seed and its place in the batch, not on the others
    (alone,) = planner.plan([request], 3)
    assert alone is not None and np.array_equal(alone.q, paths[0].q)


def test_a_spent_budget_is_none_and_a_finer_step_still_passes_path_free() -> None:
    (path,) = OMPLTransitPlanner(OMPLConfig(max_motion_checks=1)).plan([detour_request()], 0)
    assert path is None
    fine = OMPLTransitPlanner(OMPLConfig(check_step_rad=0.02, simplify=False)).plan([detour_request()], 0)[0]
    assert fine is not None and detour_request().world.path_free(fine.q)


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="check_step_rad"):
        OMPL.validate_config({"check_step_rad": 0.1})
    with pytest.raises(ConfigError, match="speed_fraction"):
        OMPL.validate_config({"speed_fraction": 1.5})
