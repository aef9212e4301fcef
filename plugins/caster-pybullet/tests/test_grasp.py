"""Friction grasps hold every primitive through a lift, a 0.5 m/s carry and a set-down; the gear
constraint keeps the fingers symmetric; a weak gripper drops the object.

Nothing welds the object to the hand: an object that slips or drops fails these tests.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.geometry import compose_poses, invert_pose, quat_from_rotvec
from caster_core.specs import BoxShape, CapsuleShape, CylinderShape, ObjectSpec, SceneSpec, SphereShape
from caster_pybullet.bullet import pb

FPS = 24.0
LIFT_M = 0.15
CARRY_SPEED_M_S = 0.5

OBJECTS = {
    "box": (BoxShape(type="box", size=(0.05, 0.05, 0.05)), 0.025, (1.0, 0.0, 0.0, 0.0)),
    "cylinder": (CylinderShape(type="cylinder", radius=0.03, height=0.08), 0.04, (1.0, 0.0, 0.0, 0.0)),
    "lying_capsule": (CapsuleShape(type="capsule", radius=0.025, length=0.08), 0.025,
                      tuple(float(v) for v in quat_from_rotvec([0.0, np.pi / 2, 0.0]))),
    "sphere": (SphereShape(type="sphere", radius=0.03), 0.03, (1.0, 0.0, 0.0, 0.0)),
}


def pick_and_place(make_simulator, make_scripter, name: str, **config):
    shape, z, quat = OBJECTS[name]
    start, goal = np.array([0.5, -0.15, z]), np.array([0.5, 0.15, z])
    scene = SceneSpec(objects=(ObjectSpec(name=name, shape=shape, pose=(*start, *quat), mass_kg=0.2),))
    simulator = make_simulator(scene, **config)
    scripter = make_scripter(simulator)
    script = scripter.start()
    lifted, over = start + [0, 0, LIFT_M], goal + [0, 0, LIFT_M]
    carry_s = np.linalg.norm(over - lifted) / CARRY_SPEED_M_S * (np.pi / 2)
    script.add("approach", start + [0, 0, 0.12], 1.0, 0.0)
    script.add("descend", start, 0.8, 0.0)
    script.add("close", start, 0.6, 1.0)
    script.add("lift", lifted, 0.8, 1.0)
    script.add("carry", over, carry_s, 1.0)
    script.add("lower", goal, 0.8, 1.0)
    script.add("open", goal, 0.4, 0.0)
    script.add("retreat", goal + [0, 0, 0.12], 0.6, 0.0)
    q, g = scripter.joint_targets(script)
    return simulator, simulator.rollout(q[None], g[None], FPS), script, goal, (q, g)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_pick_lift_carry_place(make_simulator, make_scripter, name: str) -> None:
    _, result, script, goal, _ = pick_and_place(make_simulator, make_scripter, name)
    assert not result.unstable[0]
    obj, ee = result.object_poses[0, :, 0], result.ee_poses[0]
    held = slice(script.phases["lift"][0], script.phases["carry"][1])
    X_TO = compose_poses(invert_pose(ee[held]), obj[held])
    drift = np.linalg.norm(X_TO[:, :3] - X_TO[0, :3], axis=1)
    assert drift.max() < 0.01, f"{name} moved {drift.max():.4f} m between the fingers"
    # the object may settle up to about a centimetre between the pads as its weight comes on
    assert obj[script.phases["lift"][1] - 1, 2] - obj[0, 2] > LIFT_M - 0.015, "the object was not lifted"
    speed = np.linalg.norm(np.diff(ee[held, :3], axis=0), axis=1) * FPS
    assert speed.max() > 0.9 * CARRY_SPEED_M_S, f"the carry peaked at {speed.max():.2f} m/s"
    assert abs(obj[-1, 2] - goal[2]) < 0.005, f"{name} ends at height {obj[-1, 2]:.4f}, not on the table"
    assert np.linalg.norm(obj[-1, :2] - goal[:2]) < 0.02
    assert ee[-1, 2] - obj[-1, 2] > 0.1


def test_a_weak_gripper_drops_the_object(make_simulator, make_scripter) -> None:
    _, result, script, _, _ = pick_and_place(make_simulator, make_scripter, "box", gripper_force_n=1.0)
    lifted = result.object_poses[0, script.phases["lift"][1] - 1, 0, 2] - result.object_poses[0, 0, 0, 2]
    assert lifted < 0.05, f"a 1 N gripper lifted the box {lifted:.3f} m"


def test_the_gear_keeps_the_fingers_symmetric(make_simulator, make_scripter) -> None:
    """Bullet ignores the URDF's mimic tag; without the gear constraint the fingers close
    unevenly and shove the object sideways. Closed on the box, both fingers sit within 1 mm of
    each other and the box keeps its place."""
    simulator, _, script, _, (q, g) = pick_and_place(make_simulator, make_scripter, "box")
    world = simulator.world
    world.build()
    world.set_state(simulator.state)
    end = script.phases["close"][1]
    steps = int(round(end / (FPS * simulator.config.timestep_s)))
    frame = 0
    for step in range(steps):
        if step * simulator.config.timestep_s * FPS >= frame:
            world.command(q[frame], simulator.plan.robot.finger_open_m * (1.0 - g[frame]))
            frame += 1
        pb.stepSimulation(physicsClientId=world.client)
    left, right = (pb.getJointState(world.robot, j, physicsClientId=world.client)[0] for j in world.fingers)
    assert left < 0.03 and right < 0.03, "the fingers did not close on the box"
    assert abs(left - right) < 1e-3, f"fingers at {left:.4f} and {right:.4f} m"
    assert abs(world.object_poses()[0, 1] - (-0.15)) < 0.003
