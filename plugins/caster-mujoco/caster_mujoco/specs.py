"""The ``mujoco`` Simulator's config and spec. Light: imports neither MuJoCo nor the simulator.

Pipeline stage block::

    simulator: {plugin: mujoco, timestep_s: 0.002}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

__all__ = ["MujocoConfig", "MUJOCO"]


class MujocoConfig(PluginConfig):
    """Physics, control and rendering settings of the MuJoCo twin."""

    timestep_s: float = Field(
        default=0.002, gt=0, le=0.01,
        description="Physics step (s); each video frame is simulated as the steps that fall inside it.",
    )
    integrator: Literal["euler", "implicitfast", "implicit", "rk4"] = Field(
        default="implicitfast", description="MuJoCo's numerical integrator."
    )
    num_threads: int | None = Field(
        default=None, ge=1, description="Threads of mujoco.rollout; null = one per CPU core."
    )
    rows_per_call: int = Field(
        default=32, ge=1,
        description=(
            "Candidates simulated per chunk (each row is its own mujoco.rollout call on the thread pool). A chunk "
            "records each physics step of its rows, so this bounds memory (about rows x steps x (state + sensors) x 8 bytes)."
        ),
    )
    sleep: bool = Field(
        default=False,
        description=(
            "Let bodies at rest sleep (MuJoCo's mjENBL_SLEEP): their contacts are skipped until something touches "
            "them. Scenes whose containers rest on the table run about 10x faster; chaotic pours come out differently "
            "(docs/simulators/mujoco.md)."
        ),
    )
    wall_clearance_m: float = Field(
        default=0.0005, ge=0, le=0.005,
        description=(
            "Round containers (pan, bowl, bucket): cut the wall cells this far above the underside, so an upright "
            "container stands on its bottom disc alone, not on 16-64 wall cells too (the same shape for pans and "
            "buckets; container scenes 2-20x faster, and a bowl set in a bowl comes to rest instead of rocking on "
            "its cells; docs/simulators/mujoco.md). 0 = the parts as lowered."
        ),
    )
    impratio: float = Field(
        default=10.0, ge=1,
        description="Ratio of frictional to normal constraint impedance (elliptic cones); high values stop grasped objects slipping.",
    )
    arm_kp: tuple[float, ...] = Field(
        default=(4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0), min_length=1,
        description="Stiffness of each arm joint's position actuator (N m/rad), one per arm joint.",
    )
    arm_damping_ratio: float = Field(
        default=1.0, gt=0, description="Damping of the arm's position actuators as a ratio of critical damping."
    )
    gripper_force_n: float = Field(
        default=70.0, gt=0, description="Largest force (N) the gripper actuator pulls the fingers together with."
    )
    finger_friction: tuple[float, float, float] = Field(
        default=(1.5, 0.02, 0.001),
        description="Sliding, torsional and rolling friction of the finger pads (MuJoCo combines geom pairs by their maximum).",
    )
    unstable_speed_m_s: float = Field(
        default=20.0, gt=0,
        description="A candidate in which anything ever moves faster than this (m/s; free and sliding joints) is flagged unstable.",
    )
    unstable_spin_rad_s: float = Field(
        default=300.0, gt=0,
        description="A candidate in which anything ever turns faster than this (rad/s; hinges and free rotations) is flagged unstable.",
    )
    shadows: bool = Field(default=False, description="Render shadows (slower on a CPU renderer).")

    @field_validator("arm_kp")
    @classmethod
    def _positive_gains(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if any(not k > 0 for k in value):
            raise ValueError(f"every arm_kp gain must be > 0, got {list(value)}")
        return value

    @field_validator("finger_friction")
    @classmethod
    def _non_negative_friction(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(f < 0 for f in value):
            raise ValueError(f"finger_friction must be >= 0, got {list(value)}")
        return value


MUJOCO = PluginSpec(
    kind=Kind.SIMULATOR,
    name="mujoco",
    factory="caster_mujoco.simulator:MujocoSimulator",
    config=MujocoConfig,
    summary="MuJoCo twin: the Panda from its URDF, friction grasps, batched rollouts, RGB-D and segmentation renders.",
    capabilities=frozenset({"render", "robot", "pose_render", "record", "closed_loop"}),
    install_hint=(
        "pip install -e plugins/caster-mujoco; rendering needs EGL (apt-get install libegl1 libgl1-mesa-dri) "
        "or MUJOCO_GL=osmesa with libosmesa6"
    ),
)
"""The ``mujoco`` simulator."""
