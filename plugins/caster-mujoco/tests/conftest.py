"""Shared helpers of the caster-mujoco tests: scripted TCP paths turned into joint targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from caster_core.geometry import compose_poses, invert_pose
from caster_core.kinematics import RobotKinematics
from caster_mujoco.simulator import MujocoSimulator
from caster_mujoco.specs import MujocoConfig

FPS = 24.0


def smooth_segment(p0: np.ndarray, p1: np.ndarray, duration_s: float, fps: float = FPS) -> np.ndarray:
    """Positions ``(n, 3)`` from ``p0`` to ``p1`` with a cosine speed profile, one per frame
    (the first frame is already one step along); its peak speed is ``pi/2`` times the mean."""
    n = max(1, int(round(duration_s * fps)))
    s = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, n + 1) / n))
    return p0 + (p1 - p0) * s[:, None]


@dataclass
class Script:
    """A scripted TCP path: positions ``(T, 3)`` in W, gripper targets ``(T,)`` and the frame
    range ``[start, end)`` of each named phase."""

    positions: list[np.ndarray]
    gripper: list[float]
    phases: dict[str, tuple[int, int]]

    def add(self, name: str, p1: np.ndarray, duration_s: float, gripper: float) -> None:
        p0 = self.positions[-1][-1]
        segment = smooth_segment(p0, np.asarray(p1, float), duration_s)
        start = sum(len(p) for p in self.positions)
        self.positions.append(segment)
        self.gripper.extend([gripper] * len(segment))
        self.phases[name] = (start, start + len(segment))

    def path(self) -> np.ndarray:
        return np.concatenate(self.positions[1:])


class Scripter:
    """Builds top-down scripts for a loaded simulator and solves them with the core IK."""

    def __init__(self, simulator: MujocoSimulator) -> None:
        self.simulator = simulator
        built = simulator.built
        self.kinematics = RobotKinematics.load(built.robot)
        self.X_WB = np.asarray(built.scene.robot.base_pose, float)
        self.X_WT_home = compose_poses(self.X_WB, self.kinematics.tcp_pose(built.robot.home))

    def start(self) -> Script:
        return Script([self.X_WT_home[None, :3]], [], {})

    def joint_targets(self, script: Script) -> tuple[np.ndarray, np.ndarray]:
        """Joint targets ``(T, J)`` for the script's positions with the home orientation
        (pointing down), and its gripper targets ``(T,)``."""
        positions = script.path()
        X_WT = np.concatenate([positions, np.repeat(self.X_WT_home[None, 3:], len(positions), axis=0)], axis=1)
        X_BT = compose_poses(invert_pose(self.X_WB), X_WT)
        result = self.kinematics.solve_ik(X_BT, self.kinematics.home)
        assert result.success.all(), f"IK failed at frames {np.flatnonzero(~result.success)}"
        return result.q, np.asarray(script.gripper, float)


@pytest.fixture
def make_simulator():
    """``make_simulator(scene, **config)`` -> a loaded :class:`MujocoSimulator`."""
    built: list[MujocoSimulator] = []

    def make(scene, **config) -> MujocoSimulator:
        simulator = MujocoSimulator(MujocoConfig(**config))
        simulator.load(scene)
        built.append(simulator)
        return simulator

    yield make
    for simulator in built:
        simulator.close()


@pytest.fixture
def make_scripter():
    """``make_scripter(simulator)`` -> a :class:`Scripter` for that simulator's robot."""
    return Scripter
