"""The simulator contract suite against ``pybullet``, the entry point, and a light spec module."""

from __future__ import annotations

import subprocess
import sys

import pytest

from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.contracts.base import checks_for
from caster_pybullet.specs import PYBULLET


# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice (mujoco's run of the simulator suite stays in it).
@pytest.mark.slow
@parametrize_with_contracts(PYBULLET)
def test_contract(contract) -> None:
    contract()


def test_robot_and_render_checks_apply() -> None:
    names = {check.name for check in checks_for(PYBULLET)}
    assert {"simulator.render_shapes", "simulator.ee_poses_match_kinematics", "simulator.pose_render_places_objects",
            "simulator.batched_equals_sequential"} <= names


def test_installed_entry_point_loads() -> None:
    entry = Registry.discover().find("pybullet", "simulator")
    assert entry.ok, entry.error
    assert entry.distribution == "caster-pybullet"
    assert entry.spec is PYBULLET


def test_spec_imports_nothing_heavy() -> None:
    code = (
        "import sys, caster_pybullet.specs\n"
        "heavy = [m for m in ('pybullet', 'caster_pybullet.simulator', 'caster_pybullet.world') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
