"""Shared helpers of the caster-pybullet tests: scripted TCP paths turned into joint targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from caster_core.geometry import compose_poses, invert_pose
from caster_core.kinematics import RobotKinematics
from caster_pybullet.simulator import PybulletSimulator
from caster_pybullet.specs import PybulletConfig

FPS = 24.0


def smooth_segment(p0: np.ndarray, p1: np.ndarray, duration_s: float, fps: float = FPS) -> np.ndarray:
    """Positions ``(n, 3)`` from ``p0`` to ``p1`` with a cosine speed profile, one per frame."""
    n = max(1, int(round(duration_s * fps)))
    s = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, n + 1) / n))
    return p0 + (p1 - p0) * s[:, None]


@dataclass
class Script:
    """A scripted TCP path: positions in W, gripper targets and the frame range of each phase."""

    positions: list[np.ndarray]
    gripper: list[float]
    phases: dict[str, tuple[int, int]]

    def add(self, name: str, p1: np.ndarray, duration_s: float, gripper: float) -> None:
        p0 = self.positions[-1][-1]
        segment = smooth_segment(p0, np.asarray(p1, float), duration_s)
        start = sum(len(p) for p in self.positions[1:])
        self.positions.append(segment)
        self.gripper.extend([gripper] * len(segment))
        self.phases[name] = (start, start + len(segment))

    def path(self) -> np.ndarray:
        return np.concatenate(self.positions[1:])


class Scripter:
    """Top-down scripts for a loaded simulator, solved with the core IK."""

    def __init__(self, simulator: PybulletSimulator) -> None:
        plan = simulator.plan
        self.kinematics = RobotKinematics.load(plan.robot)
        self.X_WB = np.asarray(plan.X_WB, float)
        self.X_WT_home = compose_poses(self.X_WB, self.kinematics.tcp_pose(plan.robot.home))

    def start(self) -> Script:
        return Script([self.X_WT_home[None, :3]], [], {})

    def joint_targets(self, script: Script) -> tuple[np.ndarray, np.ndarray]:
        positions = script.path()
        X_WT = np.concatenate([positions, np.repeat(self.X_WT_home[None, 3:], len(positions), axis=0)], axis=1)
        result = self.kinematics.solve_ik(compose_poses(invert_pose(self.X_WB), X_WT), self.kinematics.home)
        assert result.success.all(), f"IK failed at frames {np.flatnonzero(~result.success)}"
        return result.q, np.asarray(script.gripper, float)


@pytest.fixture
def make_simulator():
    """``make_simulator(scene, **config)`` -> a loaded in-process :class:`PybulletSimulator`."""
    built: list[PybulletSimulator] = []

    def make(scene, **config) -> PybulletSimulator:
        config.setdefault("num_processes", 1)
        simulator = PybulletSimulator(PybulletConfig(**config))
        simulator.load(scene)
        built.append(simulator)
        return simulator

    yield make
    for simulator in built:
        simulator.close()


@pytest.fixture
def make_scripter():
    return Scripter
