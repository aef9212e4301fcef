"""The gripper actuator closes the fingers smoothly to its target and holds them there, on
every integrator.

Its velocity gain acts on a tendon across the two finger branches, which MuJoCo integrates
explicitly (on every integrator since 4.2.0, on ``euler`` and ``rk4`` before): without the
finger drive's armature the explicit damping is unstable at a 2 ms step and the fingers chatter
at +-2.3 m/s, a few millimetres wide of the target, so no grasp closes (model.FINGER_ARMATURE).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from caster_core.testing.fixtures import tiny_scene


def close_to(make_simulator, integrator: str, opening_m: float, seconds: float = 0.6) -> tuple[np.ndarray, np.ndarray, float]:
    """Arm held at home, the gripper told to hold ``opening_m`` from open: the finger
    positions and speeds at the end, and the fastest finger speed on the way (m/s)."""
    simulator = make_simulator(tiny_scene(), integrator=integrator)
    built = simulator.built
    model, data = built.model, mujoco.MjData(built.model)
    mujoco.mj_copyData(data, model, simulator.data)
    dofs = [int(model.jnt_dofadr[model.joint(name).id]) for name in built.robot.finger_joints]
    data.ctrl[built.num_joints] = opening_m
    peak = 0.0
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
        peak = max(peak, float(np.abs(data.qvel[dofs]).max()))
    return data.qpos[built.finger_qpos].copy(), data.qvel[dofs].copy(), peak


@pytest.mark.parametrize("integrator", ["implicitfast", "implicit", "euler", "rk4"])
def test_the_fingers_settle_at_a_half_open_target(make_simulator, integrator: str) -> None:
    fingers, speed, peak = close_to(make_simulator, integrator, 0.02)
    np.testing.assert_allclose(fingers, 0.02, atol=5e-4)
    assert np.abs(speed).max() < 0.01, f"the fingers still move at {speed} m/s"
    assert peak < 0.5, f"the fingers reached {peak:.2f} m/s"


@pytest.mark.parametrize("integrator", ["implicitfast", "euler"])
def test_the_fingers_close_at_the_designed_speed(make_simulator, integrator: str) -> None:
    """From open to shut: about GRIPPER_KP * 0.04 / GRIPPER_KV = 0.4 m/s at most, not a slam."""
    fingers, speed, peak = close_to(make_simulator, integrator, 0.0)
    assert (fingers < 1e-3).all() and np.abs(speed).max() < 0.01
    assert 0.2 < peak < 0.5, f"the fingers closed at up to {peak:.2f} m/s"
