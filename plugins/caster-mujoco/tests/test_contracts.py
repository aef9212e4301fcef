"""The simulator contract suite against ``mujoco``, the entry point, and a light spec module."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from caster_core.geometry import compose_poses, invert_pose
from caster_core.plugin import PluginSpec
from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.contracts.base import checks_for, run_check
from caster_core.types import RolloutBatch
from caster_mujoco.simulator import MujocoSimulator
from caster_mujoco.specs import MUJOCO, MujocoConfig


@parametrize_with_contracts(MUJOCO)
def test_contract(contract) -> None:
    contract()


def test_robot_checks_apply() -> None:
    names = {check.name for check in checks_for(MUJOCO)}
    assert {"simulator.render_shapes", "simulator.ee_poses_match_kinematics", "simulator.pose_render_places_objects"} <= names


def test_installed_entry_point_loads() -> None:
    entry = Registry.discover().find("mujoco", "simulator")
    assert entry.ok, entry.error
    assert entry.distribution == "caster-mujoco"
    assert entry.spec is MUJOCO


def test_spec_imports_nothing_heavy() -> None:
    code = (
        "import sys, caster_mujoco.specs\n"
        "heavy = [m for m in ('mujoco', 'caster_mujoco.simulator', 'caster_mujoco.model') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


class BaseFrameTCP(MujocoSimulator):
    """Broken on purpose: reports the TCP in the robot base frame instead of the world frame."""

    def rollout(self, joint_targets, gripper_targets, fps):  # noqa: ANN001, ANN201 - test double
        result = super().rollout(joint_targets, gripper_targets, fps)
        X_BW = invert_pose(self.built.scene.robot.base_pose)
        return RolloutBatch(
            object_names=result.object_names, object_poses=result.object_poses,
            ee_poses=compose_poses(X_BW, result.ee_poses), joint_positions=result.joint_positions,
            peak_contact_force_n=result.peak_contact_force_n, joint_limit_margin=result.joint_limit_margin,
            unstable=result.unstable,
        )


def test_tcp_check_catches_a_frame_mistake() -> None:
    broken = PluginSpec(kind=MUJOCO.kind, name="mujoco_base_frame_tcp", factory=BaseFrameTCP, config=MujocoConfig,
                        capabilities=MUJOCO.capabilities)
    check = next(c for c in checks_for(broken) if c.name == "simulator.ee_poses_match_kinematics")
    result = run_check(check, broken)
    assert not result.passed
    assert "mm from the kinematics' TCP" in result.message


class FrozenPoses(MujocoSimulator):
    """Broken on purpose: render_poses ignores the poses and renders the scene as loaded."""

    def render_poses(self, camera, object_poses, robot_q=None, **kwargs):  # noqa: ANN001, ANN003, ANN201 - test double
        still = np.repeat(np.asarray(object_poses)[:1], len(object_poses), axis=0)
        still[:] = [self.built.scene.object(n).pose for n in self.object_names]
        return super().render_poses(camera, still, robot_q, **kwargs)


def test_pose_render_check_catches_ignored_poses() -> None:
    broken = PluginSpec(kind=MUJOCO.kind, name="mujoco_frozen", factory=FrozenPoses, config=MujocoConfig,
                        capabilities=MUJOCO.capabilities)
    check = next(c for c in checks_for(broken) if c.name == "simulator.pose_render_places_objects")
    result = run_check(check, broken)
    assert not result.passed
    assert "did not move it up" in result.message
