"""benchmarks/basin.py: the perturbations have the size they claim, rho is read off the fit."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from caster_core.geometry import quat_from_rotvec

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("basin", ROOT / "benchmarks" / "basin.py")
basin = importlib.util.module_from_spec(spec)
sys.modules["basin"] = basin
spec.loader.exec_module(basin)

FPS = 24.0


def carried_poses(T: int = 121, rest: int = 30) -> np.ndarray:
    """An object at rest for ``rest`` frames, then carried 0.4 m while it turns 1 rad."""
    s = np.clip((np.arange(T) - rest) / (T - 1 - rest), 0, 1)
    positions = np.stack([0.5 + 0.4 * s, 0.1 * s, 0.05 + 0.1 * np.sin(np.pi * s)], axis=1)
    quats = quat_from_rotvec(np.stack([np.zeros(T), np.zeros(T), s], axis=1))
    return np.concatenate([positions, quats], axis=1)


@pytest.mark.parametrize("kind", basin.KINDS)
@pytest.mark.parametrize("error_m", [0.01, 0.05])
def test_a_perturbation_starts_with_the_motion_and_has_its_size(kind: str, error_m: float) -> None:
    poses = carried_poses()
    t0 = basin.motion_start(poses, 0.02)
    assert 30 < t0 < 40
    moved = basin.perturb_poses(poses, kind, error_m, t0, FPS, np.random.default_rng(3))
    distance = basin.pose_distance_m(moved, poses)
    assert np.all(distance[:t0] < 1e-9)
    rms = np.sqrt(np.mean(distance[t0:] ** 2))
    if kind == "offset":  # the full offset once eased in
        assert distance[-1] == pytest.approx(np.sqrt(2) * error_m, rel=1e-6)
    else:
        assert rms == pytest.approx(error_m, rel=1e-3)
    again = basin.perturb_poses(poses, kind, error_m, t0, FPS, np.random.default_rng(3))
    np.testing.assert_array_equal(moved, again)
    np.testing.assert_allclose(np.linalg.norm(moved[:, 3:], axis=1), 1.0)


def test_a_time_warp_keeps_the_path_and_runs_forward() -> None:
    poses = carried_poses()
    warped = basin.perturb_poses(poses, "warp", 0.03, 34, FPS, np.random.default_rng(0))
    x = warped[:, 0]
    assert np.all(np.diff(x) >= -1e-12)  # the object never goes back along its (monotone) path
    assert x[-1] == pytest.approx(poses[-1, 0])


def test_zero_error_changes_nothing() -> None:
    poses = carried_poses()
    for kind in basin.KINDS:
        np.testing.assert_array_equal(basin.perturb_poses(poses, kind, 0.0, 34, FPS, np.random.default_rng(0)), poses)


def test_rho_is_where_the_non_increasing_fit_halves() -> None:
    errors = [0.0, 0.01, 0.02, 0.04, 0.08]
    success = [1.0, 1.0, 0.8, 0.2, 0.0]
    assert basin.estimate_rho(errors, success, [1] * 5) == pytest.approx(0.02 + (0.8 - 0.5) / (0.8 - 0.2) * 0.02)
    # a bump upwards is pooled away: the fit never rises with the error
    np.testing.assert_allclose(basin.non_increasing([1.0, 0.4, 0.6, 0.0], [1, 1, 1, 1]), [1.0, 0.5, 0.5, 0.0])
    assert basin.estimate_rho([0.0, 0.1], [1.0, 0.9], [1, 1]) is None  # success never halves
    assert basin.estimate_rho([0.0, 0.1], [0.0, 0.0], [1, 1]) is None  # nothing to halve


def test_feature_error_is_the_weighted_rms_distance() -> None:
    from caster_core.types import FeatureReference

    truth = FeatureReference(reference=np.zeros((4, 3)), weights=np.ones(4), relations=())
    ref = FeatureReference(reference=np.array([[0.03, 0.04, 0]] * 2 + [[0, 0, 0]] * 2), weights=np.array([1, 1, 0, 0.0]),
                           relations=())
    assert basin.feature_error_m(ref, truth) == pytest.approx(0.05)


def test_bad_arguments_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="seeds 0..19 are the bench's"):
        basin.main(["--tasks", "close_lid", "--first-seed", "3", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="unknown"):
        basin.main(["--tasks", "close_lid", "--kinds", "shake", "--out", str(tmp_path)])


def test_summary_gives_rho_pooled_and_per_kind() -> None:
    def cell(kind: str, error: float, success: float) -> dict:
        return {"kind": kind, "success": success, "seed_error_m": error,
                "runs": [{"seed_error_m": error, "success_rate": success, "executions": 3}]}

    cells = {"none_0mm": cell("none", 0.0, 1.0), "offset_40mm": cell("offset", 0.04, 1.0), "offset_80mm": cell("offset", 0.08, 0.0),
             "warp_80mm": cell("warp", 0.08, 1.0), "warp_160mm": cell("warp", 0.16, 1.0)}
    summary = basin.summarize(cells, [{"seed_error_m": 0.03, "success_rate": 1.0}, {"seed_error_m": 0.05, "success_rate": 0.0}])
    assert summary["rho_m_by_kind"]["offset"] == pytest.approx(0.06)
    assert summary["rho_m_by_kind"]["warp"] is None  # success never halves under a warp
    assert summary["sigma_m"] == pytest.approx(np.sqrt((0.03**2 + 0.05**2) / 2))
    assert summary["bench_success"] == 0.5 and summary["bench_runs"] == 2
