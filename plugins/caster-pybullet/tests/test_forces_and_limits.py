"""Contact forces on objects the robot touches (directly or through what it holds) and
joint-limit violations show up in the rollout."""

from __future__ import annotations

import numpy as np

from caster_core.testing.fixtures import tiny_scene

FPS = 24.0


def sweep(make_simulator, make_scripter, end_x: float):
    """The closed gripper comes down at x = 0.45 between the block and the bowl and sweeps
    along +x to ``end_x`` at finger height (the mug stands at x = 0.61 .. 0.69)."""
    simulator = make_simulator(tiny_scene())
    scripter = make_scripter(simulator)
    script = scripter.start()
    script.add("above", np.array([0.45, 0.0, 0.25]), 0.8, 1.0)
    script.add("down", np.array([0.45, 0.0, 0.05]), 0.6, 1.0)
    script.add("sweep", np.array([end_x, 0.0, 0.05]), 1.0, 1.0)
    q, g = scripter.joint_targets(script)
    result = simulator.rollout(q[None], g[None], FPS)
    assert not result.unstable[0]
    return dict(zip(result.object_names, result.peak_contact_force_n[0])), result


def test_pushing_an_object_is_a_peak_contact_force(make_simulator, make_scripter) -> None:
    pushed, result = sweep(make_simulator, make_scripter, end_x=0.75)
    spared, _ = sweep(make_simulator, make_scripter, end_x=0.55)
    assert pushed["mug"] > 5.0, pushed
    assert spared["mug"] == 0.0, spared
    assert pushed["block"] == pushed["bowl"] == spared["block"] == spared["bowl"] == 0.0
    mug = result.object_names.index("mug")
    assert result.object_poses[0, -1, mug, 0] > 0.65 + 0.02, "the sweep should have shoved the mug along +x"


def test_force_through_a_held_object(make_simulator, make_scripter) -> None:
    """Carrying the block into the mug: the block's leading face is 1.6 cm ahead of the
    fingers, so only the held block touches the mug."""
    simulator = make_simulator(tiny_scene())
    scripter = make_scripter(simulator)
    script = scripter.start()
    block = np.array([0.45, -0.10, 0.025])
    script.add("above", block + [0, 0, 0.12], 1.0, 0.0)
    script.add("descend", block, 0.8, 0.0)
    script.add("close", block, 0.6, 1.0)
    script.add("lift", block + [0, 0, 0.04], 0.6, 1.0)
    script.add("align", np.array([0.50, 0.0, 0.065]), 0.8, 1.0)
    script.add("push", np.array([0.605, 0.0, 0.065]), 1.0, 1.0)
    q, g = scripter.joint_targets(script)
    result = simulator.rollout(q[None], g[None], FPS)
    assert not result.unstable[0]
    peak = dict(zip(result.object_names, result.peak_contact_force_n[0]))
    assert peak["mug"] > 1.0, peak
    assert peak["bowl"] == 0.0
    assert peak["block"] > 0.0  # the grip itself


def test_targets_beyond_a_joint_limit_are_a_violation(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    world, robot = simulator.world, simulator.plan.robot
    T = 48
    q = np.repeat(robot.home[None, None], 2, axis=0).repeat(T, axis=1)
    q[1, :, 0] = np.linspace(robot.home[0], world.upper[0] + 0.3, T)  # ramps 0.3 rad past the upper limit
    result = simulator.rollout(q, np.zeros((2, T)), FPS)
    assert not result.unstable.any()
    home_margin = np.minimum(robot.home - world.lower, world.upper - robot.home).min()
    np.testing.assert_allclose(result.joint_limit_margin[0], home_margin, atol=0.02)
    assert result.joint_limit_margin[0] > 0
    # the motors clamp the target to the limit, so the joint stays inside; the target reports -0.3 rad
    np.testing.assert_allclose(result.joint_limit_margin[1], -0.3, atol=1e-9)
    assert result.joint_positions[1, :, 0].max() < world.upper[0] + 0.01
    assert result.joint_positions[1, -1, 0] > world.upper[0] - 0.01
