"""The ``pybullet`` Simulator's config and spec. Light: imports neither PyBullet nor the simulator.

Pipeline stage block::

    simulator: {plugin: pybullet, timestep_s: 0.004166666666666667}
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from caster_core.errors import ConfigError
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["PybulletConfig", "PYBULLET", "MUJOCO_ONLY_OPTIONS"]

MUJOCO_ONLY_OPTIONS: dict[str, str] = {
    "integrator": "Bullet has one integrator (semi-implicit Euler)",
    "impratio": "Bullet has no elliptic friction cones or impedance ratio",
    "sleep": "sleeping bodies would make a row depend on its history; the twin keeps every body awake",
    "num_threads": "rollouts run in processes here: use num_processes",
    "rows_per_call": "each row is simulated on its own: there is no call size to set",
    "arm_kp": "the arm is driven by Bullet's joint motors: use position_gain and velocity_gain",
    "arm_damping_ratio": "the arm is driven by Bullet's joint motors: use velocity_gain",
}
"""Options of the ``mujoco`` twin that PyBullet has no counterpart for, with the reason; giving
one to ``pybullet`` is a :class:`~caster_core.errors.ConfigError`, not silently ignored."""


class PybulletConfig(PluginConfig):
    """Physics, control and rendering settings of the PyBullet twin."""

    timestep_s: float = Field(
        default=1.0 / 240.0, gt=0, le=0.01,
        description="Physics step (s); each video frame is simulated as the steps that fall inside it.",
    )
    solver_iterations: int = Field(default=50, ge=1, le=1000, description="Iterations of Bullet's constraint solver per step.")
    num_processes: int | None = Field(
        default=None, ge=1, description="Worker processes rollout rows are spread over; null = one per CPU core, 1 = in-process."
    )
    position_gain: float = Field(
        default=0.3, gt=0, le=1.0,
        description="Bullet's joint-motor position gain of the arm (the fraction of the position error corrected per step).",
    )
    velocity_gain: float = Field(default=1.0, gt=0, le=1.0, description="Bullet's joint-motor velocity gain of the arm.")
    gripper_force_n: float = Field(
        default=70.0, gt=0, description="Largest force (N) the gripper closes with, split evenly over the two fingers."
    )
    gripper_speed_m_s: float = Field(default=0.2, gt=0, description="Fastest speed of each finger (m/s).")
    finger_friction: float = Field(
        default=1.5, ge=0, description="Sliding friction of the finger pads (Bullet multiplies two bodies' frictions)."
    )
    finger_spinning_friction: float = Field(
        default=0.02, ge=0,
        description="Torsional friction of the finger pads (m); stops a held object pivoting between them.",
    )
    spinning_friction: float = Field(default=0.005, ge=0, description="Torsional friction of objects (m).")
    rolling_friction: float = Field(default=0.0001, ge=0, description="Rolling friction of objects (m).")
    unstable_speed_m_s: float = Field(
        default=20.0, gt=0, description="A candidate in which an object moves faster than this (m/s) at a frame end is flagged unstable."
    )
    unstable_spin_rad_s: float = Field(
        default=300.0, gt=0,
        description="A candidate in which an object or joint turns faster than this (rad/s) at a frame end is flagged unstable.",
    )
    renderer: Literal["auto", "egl", "tiny"] = Field(
        default="auto",
        description="Image renderer: egl (the EGL plugin, OpenGL), tiny (Bullet's CPU TinyRenderer), auto = egl when it loads.",
    )
    shadows: bool = Field(default=False, description="Render shadows.")

    @model_validator(mode="before")
    @classmethod
    def _no_mujoco_options(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for name in data:
                if name in MUJOCO_ONLY_OPTIONS:
                    raise ConfigError(
                        f"pybullet simulator: option '{name}' belongs to the mujoco twin: {MUJOCO_ONLY_OPTIONS[name]}",
                        "remove it from the simulator block, or use plugin: mujoco (docs/simulators/pybullet.md lists the options)",
                    )
        return data


PYBULLET = PluginSpec(
    kind=Kind.SIMULATOR,
    name="pybullet",
    factory="caster_pybullet.simulator:PybulletSimulator",
    config=PybulletConfig,
    summary="PyBullet twin: the same Panda URDF and scenes, gear-coupled fingers, friction grasps, rollouts over processes, RGB-D and segmentation.",
    capabilities=frozenset({"render", "robot", "pose_render"}),
    install_hint="pip install -e plugins/caster-pybullet (pybullet 3.2.7 wheel)",
)
"""The ``pybullet`` simulator."""
