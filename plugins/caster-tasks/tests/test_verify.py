"""``caster tasks verify``: every reference of the paper suite makes the MuJoCo twin succeed
and doing nothing fails; a reference that misses is reported and exits 1."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from caster_core.cli.main import main
from caster_core.kinematics import RobotKinematics
from caster_core.plugin import Kind, PluginSpec
from caster_core.registry import Registry
from caster_tasks.specs import PAPER
from caster_tasks.suite import PaperSuite

os.environ.setdefault("MUJOCO_GL", "egl")

TASK_COUNT = 12


def _results(out: str) -> dict[str, dict]:
    rows = [json.loads(line) for line in out.splitlines() if line.strip()]
    return {row["task"]: row for row in rows}


def _check(results: dict[str, dict], err: str) -> None:
    failing = {name: row["reasons"] for name, row in results.items()
               if not row["reference_success"] or row["do_nothing_success"] is not False}
    assert failing == {}
    for name, row in results.items():
        assert set(row) == {"task", "reference_success", "do_nothing_success", "reasons", "duration_s"}
        assert row["reasons"]["reference"] == [] and row["reasons"]["do_nothing"], name
        assert f"{name}: ok" in err


def test_verify_the_simplest_tasks(capsys) -> None:
    for name in ("block_in_basket", "close_lid", "plate_orange"):
        assert main(["tasks", "verify", name, "--simulator", "mujoco"]) == 0
        captured = capsys.readouterr()
        results = _results(captured.out)
        assert list(results) == [name]
        _check(results, captured.err)


@pytest.mark.slow
def test_verify_all_every_reference_succeeds_and_doing_nothing_fails(capsys) -> None:
    """About 20 s on 2 cores (banana_in_pan and the two pours take half of it)."""
    code = main(["tasks", "verify", "--all", "--simulator", "mujoco"])
    captured = capsys.readouterr()
    results = _results(captured.out)
    assert len(results) == TASK_COUNT
    _check(results, captured.err)
    assert code == 0


def test_references_are_on_the_task_clock_within_joint_limits() -> None:
    suite = PaperSuite()
    kinematics = RobotKinematics.load("panda")
    for name in ("block_in_basket", "close_lid", "pile_blocks"):
        task = suite.load(name)
        q, g = suite.reference(name)
        assert q.shape == (task.clock.num_frames, kinematics.num_joints)
        assert g.shape == (task.clock.num_frames,)
        assert ((g >= 0.0) & (g <= 1.0)).all()
        assert (q >= kinematics.lower).all() and (q <= kinematics.upper).all()
        np.testing.assert_allclose(q[0], kinematics.home, atol=0.05)  # it starts at home
    # pile_blocks grasps twice: the gripper closes, opens, closes and opens again.
    _, g = suite.reference("pile_blocks")
    closed = g > 0.5
    assert np.count_nonzero(np.diff(closed.astype(int)) == 1) == 2


class _IdleSuite(PaperSuite):
    """The paper tasks with a reference that holds the home pose: it must be reported failing."""

    def reference(self, name: str):
        task = self.load(name)
        q = RobotKinematics.load("panda").home
        return np.repeat(q[None], task.clock.num_frames, axis=0), np.zeros(task.clock.num_frames)


def test_verify_reports_a_reference_that_misses_and_exits_1(capsys) -> None:
    idle = PluginSpec(kind=Kind.TASK_SUITE, name="idle", factory=lambda config: _IdleSuite(config),
                      capabilities=frozenset({"reference"}))
    discovered = Registry.discover()
    simulator = discovered.get(Kind.SIMULATOR, "mujoco")
    registry = Registry.from_specs([idle, simulator])
    code = main(["tasks", "verify", "block_in_basket"], registry_factory=lambda: registry)
    captured = capsys.readouterr()
    row = _results(captured.out)["block_in_basket"]
    assert code == 1
    assert row["reference_success"] is False and row["do_nothing_success"] is False
    assert any("inside(block, basket)" in reason for reason in row["reasons"]["reference"])
    assert "block_in_basket: FAILED" in captured.err and "1 of 1 task(s) failed" in captured.err


def test_verify_refuses_a_suite_without_references(capsys) -> None:
    plain = PluginSpec(kind=Kind.TASK_SUITE, name="plain", factory=PAPER.factory)
    registry = Registry.from_specs([plain, Registry.discover().get(Kind.SIMULATOR, "mujoco")])
    assert main(["tasks", "verify", "close_lid"], registry_factory=lambda: registry) == 1
    assert "capability 'reference'" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["tasks", "verify"], ["tasks", "verify", "close_lid", "--all"]])
def test_verify_wants_one_name_or_all(capsys, argv: list[str]) -> None:
    assert main(argv) == 2
    assert "give a task NAME or --all" in capsys.readouterr().err
