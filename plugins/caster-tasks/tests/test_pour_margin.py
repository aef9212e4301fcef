"""The pour references clear their ``poured_fraction`` line with room to spare, open loop:
at least 15 points above it (65 % of the water when the line is 50 %) with the vessel shifted
over a +-1 cm grid, in the MuJoCo twin's default config and in the pipelines' (``sleep:
true``), in the protocol's evaluation worlds, and in PyBullet; the same pour aimed 15 cm away
from the receiver, onto the table, fails. The replays are those of
``scripts/perturbation_probe.py``."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_tasks.references import reference_trajectory
from caster_tasks.suite import PaperSuite

os.environ.setdefault("MUJOCO_GL", "egl")

MARGIN = 0.15
"""How far above its predicate's line a reference's poured share must be."""
GRID_M = (-0.01, 0.0, 0.01)
POURS = ("pour_cup", "pour_kettle")
WRONG_GOAL_M = 0.15


def _probe():
    path = Path(__file__).resolve().parents[1] / "scripts" / "perturbation_probe.py"
    spec = importlib.util.spec_from_file_location("perturbation_probe", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


probe = _probe()


def _line(task: TaskSpec) -> float:
    (pour,) = probe.pour_predicates(task.success)
    return pour.min_fraction


def _simulator(name: str, config: dict | None = None):
    return Registry.discover().create("simulator", name, config or {})


def _poured(simulator, world: TaskSpec, q: np.ndarray, g: np.ndarray) -> tuple[bool, float]:
    passed, (fraction,), _ = probe.replay(simulator, world, q, g)
    return passed, fraction


def _check_grid(simulator_name: str, config: dict | None, names: tuple[str, ...] = POURS,
                shifts: tuple[tuple[float, float], ...] = probe.grid_shifts(GRID_M)) -> None:
    suite = PaperSuite()
    simulator = _simulator(simulator_name, config)
    short = {}
    try:
        for name in names:
            task = suite.load(name)
            q, g = suite.reference(name)
            for dx, dy in shifts:
                passed, fraction = _poured(simulator, probe.shifted(task, dx, dy), q, g)
                if not passed or fraction < _line(task) + MARGIN - 1e-9:
                    short[(name, dx, dy)] = fraction
    finally:
        simulator.close()
    assert short == {}, f"{simulator_name} {config}: poured shares below line + {MARGIN:.0%}: {short}"


def aimed_away(task: TaskSpec, dx: float, dy: float) -> TaskSpec:
    """``task`` with its receiving vessel moved by ``(dx, dy)`` (m): the scene its reference
    is scripted on for a wrong-goal pour."""
    (pour,) = probe.pour_predicates(task.success)
    data = task.model_dump(mode="json")
    for obj in data["scene"]["objects"]:
        if obj["name"] == pour.vessel:
            obj["pose"][0] += dx
            obj["pose"][1] += dy
    return TaskSpec.model_validate(data)


def _wrong_goal(name: str, simulator_name: str = "mujoco", config: dict | None = None) -> tuple[bool, float]:
    """The reference scripted for a receiver 15 cm further along +x, replayed in the real scene."""
    task = PaperSuite().load(name)
    q, g = reference_trajectory(aimed_away(task, WRONG_GOAL_M, 0.0))
    simulator = _simulator(simulator_name, config)
    try:
        return _poured(simulator, task, q, g)
    finally:
        simulator.close()


@pytest.mark.parametrize("name", POURS)
def test_pour_reference_clears_its_line_by_15_points_in_the_pipelines_twin(name: str) -> None:
    """The fast case: the nominal scene, MuJoCo with ``sleep: true`` (1-3 s)."""
    _check_grid("mujoco", {"sleep": True}, names=(name,), shifts=((0.0, 0.0),))


def test_pour_cup_aimed_15_cm_away_fails() -> None:
    passed, fraction = _wrong_goal("pour_cup", config={"sleep": True})
    assert not passed and fraction < 0.5, fraction


@pytest.mark.slow
@pytest.mark.parametrize("config", [{}, {"sleep": True}], ids=["default", "sleep"])
def test_pour_references_clear_their_line_by_15_points_over_the_shift_grid_in_mujoco(config: dict) -> None:
    """3 x 3 shifts of the vessel by -1, 0, +1 cm in x and y, both pours (20-30 s each)."""
    _check_grid("mujoco", config)


@pytest.mark.slow
def test_pour_references_clear_their_line_by_15_points_over_the_shift_grid_in_pybullet() -> None:
    _check_grid("pybullet", None)


@pytest.mark.slow
def test_pour_references_succeed_in_the_protocols_evaluation_worlds() -> None:
    """``perturb_scene(scene, default_rng([777, i]))``, i = 0..9, pipelines' MuJoCo config."""
    suite = PaperSuite()
    simulator = _simulator("mujoco", {"sleep": True})
    short = {}
    try:
        for name in POURS:
            task = suite.load(name)
            q, g = suite.reference(name)
            for i in range(10):
                passed, fraction = _poured(simulator, probe.evaluation_world(task, i), q, g)
                if not passed or fraction < _line(task) + MARGIN - 1e-9:
                    short[(name, i)] = fraction
    finally:
        simulator.close()
    assert short == {}


@pytest.mark.slow
@pytest.mark.parametrize("simulator_name", ["mujoco", "pybullet"])
def test_pour_kettle_aimed_15_cm_away_fails(simulator_name: str) -> None:
    passed, fraction = _wrong_goal("pour_kettle", simulator_name)
    assert not passed and fraction < 0.5, fraction
