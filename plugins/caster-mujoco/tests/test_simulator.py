"""Model building, the video clock, state handling, batching and stability flags."""

from __future__ import annotations

import numpy as np
import pytest

import caster_mujoco.model as model_module
from caster_core.errors import BadInputError
from caster_core.shapes import GeomPart
from caster_core.specs import BoxShape, ObjectSpec, RobotSpec, SceneSpec, SphereShape
from caster_core.testing.fixtures import tiny_scene
from caster_mujoco.simulator import MujocoSimulator, diverged, speed_limits
from caster_mujoco.specs import MujocoConfig

FPS = 24.0


def hold(simulator: MujocoSimulator, frames: int, batch: int = 1) -> tuple[np.ndarray, np.ndarray]:
    home = simulator.built.robot.home
    return np.tile(home, (batch, frames, 1)), np.zeros((batch, frames))


def wiggle(simulator: MujocoSimulator, frames: int, batch: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / FPS
    amplitude = rng.uniform(-0.4, 0.4, size=(batch, 1, simulator.num_joints))
    q = simulator.built.robot.home + amplitude * np.sin(2.0 * np.pi * t)[None, :, None]
    g = (np.arange(frames)[None] > rng.integers(1, frames, size=(batch, 1))).astype(float)
    return q, g


def test_objects_have_their_mass_and_fixtures_stay(make_simulator) -> None:
    scene = tiny_scene()
    fixed = ObjectSpec(name="shelf", shape=BoxShape(type="box", size=(0.1, 0.3, 0.2)), pose=(0.3, 0.3, 0.1, 1, 0, 0, 0),
                       fixed=True)
    simulator = make_simulator(scene.model_copy(update={"objects": (*scene.objects, fixed)}))
    model = simulator.model
    assert simulator.object_names == ("block", "bowl", "mug")
    for obj in scene.objects:
        assert model.body_subtreemass[model.body(f"object/{obj.name}").id] == pytest.approx(obj.mass_kg)
    assert model.body(f"object/{fixed.name}").jntnum == 0
    assert simulator.built.labels[4] == "shelf"


def test_mesh_parts_become_mesh_geoms(make_simulator, monkeypatch: pytest.MonkeyPatch) -> None:
    cube = np.array([[x, y, z] for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (-0.02, 0.02)], float)
    parts = (GeomPart("mesh", (), (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), cube),
             GeomPart("sphere", (0.02,), (0.0, 0.0, 0.04, 1.0, 0.0, 0.0, 0.0)))
    monkeypatch.setattr(model_module, "object_parts", lambda obj: parts)
    obj = ObjectSpec(name="thing", shape=BoxShape(type="box", size=(0.04, 0.04, 0.04)), pose=(0.5, 0, 0.021, 1, 0, 0, 0),
                     mass_kg=0.3)
    simulator = make_simulator(SceneSpec(objects=(obj,)))
    model = simulator.model
    body = model.body("object/thing").id
    geoms = np.flatnonzero(model.geom_bodyid == body)
    assert sorted(model.geom_type[geoms].tolist()) == sorted([7, 2])  # mjGEOM_MESH, mjGEOM_SPHERE
    assert model.body_subtreemass[body] == pytest.approx(0.3)
    # Uniform density: the centre of mass sits between the cube (0.04^3 m^3 at z = 0) and the
    # sphere (4/3 pi 0.02^3 m^3 at z = 0.04) in proportion to their volumes.
    cube, sphere = 0.04**3, 4.0 / 3.0 * np.pi * 0.02**3
    assert model.body_ipos[body][2] == pytest.approx(0.04 * sphere / (cube + sphere), rel=1e-6)


def test_reports_at_the_end_of_each_frame(make_simulator) -> None:
    """A ball dropped from 0.6 m has fallen g dt^2 n (n + 1) / 2 (MuJoCo's semi-implicit Euler)
    after the n = round((t + 1) / (fps dt)) steps that end frame t."""
    ball = ObjectSpec(name="ball", shape=SphereShape(type="sphere", radius=0.02), pose=(0.3, -0.3, 0.6, 1, 0, 0, 0))
    simulator = make_simulator(SceneSpec(objects=(ball,)))
    q, g = hold(simulator, 6)
    result = simulator.rollout(q, g, FPS)
    dt = simulator.config.timestep_s
    n = np.round(np.arange(1, 7) / (FPS * dt))
    np.testing.assert_allclose(result.object_poses[0, :, 0, 2], 0.6 - 9.81 * dt**2 * n * (n + 1) / 2, atol=1e-9)


def test_rows_do_not_depend_on_threads_or_chunks(make_simulator) -> None:
    scene = tiny_scene()
    reference = make_simulator(scene, num_threads=1, rows_per_call=64)
    q, g = wiggle(reference, 12, batch=5)
    expected = reference.rollout(q, g, FPS)
    for config in ({"num_threads": 2, "rows_per_call": 2}, {"num_threads": 3, "rows_per_call": 1}):
        other = make_simulator(scene, **config).rollout(q, g, FPS)
        for name in ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin"):
            np.testing.assert_array_equal(getattr(other, name), getattr(expected, name), err_msg=f"{config} {name}")


def test_gripper_targets_are_clipped(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    q, g = wiggle(simulator, 10, batch=1)
    closed = simulator.rollout(q, np.ones_like(g), FPS)
    beyond = simulator.rollout(q, np.full_like(g, 3.0), FPS)
    np.testing.assert_array_equal(closed.joint_positions, beyond.joint_positions)


def test_snapshot_round_trip_and_bad_snapshots(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    q, g = wiggle(simulator, 8, batch=2)
    state = simulator.snapshot()
    expected = simulator.rollout(q, g, FPS)
    fresh = MujocoSimulator(MujocoConfig())
    fresh.restore(state)  # restore without a prior load builds the snapshot's scene
    np.testing.assert_array_equal(fresh.rollout(q, g, FPS).object_poses, expected.object_poses)
    fresh.close()
    with pytest.raises(BadInputError, match="not a mujoco simulator snapshot"):
        simulator.restore(b"garbage")
    other = make_simulator(tiny_scene(), timestep_s=0.001)
    with pytest.raises(BadInputError, match="another config"):
        other.restore(state)


def test_clear_errors(make_simulator) -> None:
    unloaded = MujocoSimulator(MujocoConfig())
    assert unloaded.object_names == () and unloaded.num_joints == 0
    with pytest.raises(BadInputError, match="no scene"):
        unloaded.rollout(np.zeros((1, 2, 7)), np.zeros((1, 2)), FPS)
    with pytest.raises(BadInputError, match="no robot named"):
        unloaded.load(SceneSpec(robot=RobotSpec(name="ur5")))
    with pytest.raises(BadInputError, match="arm_kp has 2 gains"):
        MujocoSimulator(MujocoConfig(arm_kp=(1.0, 2.0))).load(tiny_scene())
    simulator = make_simulator(tiny_scene())
    q, g = hold(simulator, 4)
    with pytest.raises(BadInputError, match="shorter than the physics step"):
        simulator.rollout(q, g, 1000.0)
    with pytest.raises(BadInputError, match="fps"):
        simulator.rollout(q, g, float("nan"))


def test_fast_motion_is_flagged_at_a_low_speed_limit(make_simulator) -> None:
    simulator = make_simulator(tiny_scene(), unstable_spin_rad_s=0.5)
    q, g = hold(simulator, 12, batch=2)
    q[1, 2:, 0] += 1.0  # a 1 rad jump of joint 1
    result = simulator.rollout(q, g, FPS)
    assert result.unstable.tolist() == [False, True]
    assert np.isnan(result.object_poses[1]).all() and np.isfinite(result.object_poses[0]).all()


def test_diverged_rows() -> None:
    n, N, S = 4, 5, 6
    dt = 0.002
    state = np.zeros((n, N, S))
    state[:, :, 0] = dt * np.arange(1, N + 1)
    sensors = np.zeros((n, N, 2))
    state[1, 3, 4] = np.nan  # a NaN velocity
    state[2, 3:, 0] = dt * np.arange(1, 3)  # the clock restarts: MuJoCo reset the row
    state[3, 2, 5] = 100.0  # an explosion
    flags = diverged(state, sensors, dt * np.arange(1, N + 1), dt, 50.0, time_index=0, qvel=slice(4, 6))
    assert flags.tolist() == [False, True, True, True]


def test_speed_limits_by_kind_of_motion(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    model = simulator.model
    limits = speed_limits(model, 20.0, 300.0)
    built = simulator.built
    assert (limits[built.arm_dof] == 300.0).all()
    fingers = [int(model.joint(name).dofadr[0]) for name in built.robot.finger_joints]
    assert (limits[fingers] == 20.0).all()
    block = int(model.joint("object/block").dofadr[0])
    assert limits[block:block + 6].tolist() == [20.0] * 3 + [300.0] * 3


def test_a_scene_without_objects(make_simulator) -> None:
    simulator = make_simulator(SceneSpec())
    result = simulator.rollout(*hold(simulator, 4, batch=2), FPS)
    assert simulator.object_names == () and result.object_poses.shape == (2, 4, 0, 7)
    assert result.peak_contact_force_n.shape == (2, 0) and not result.unstable.any()



def test_with_sleep_rows_do_not_depend_on_what_ran_before(make_simulator) -> None:
    """MuJoCo's sleep state is not in the state vector a rollout sets: without a reset of the
    thread's MjData before each row, the second rollout of the same reference of the paper
    task ``stack_bowl`` came out different from the first. Every row of two batches, on one
    thread and on two, is the same bit for bit."""
    from caster_core.plugin import Kind
    from caster_core.registry import Registry

    registry = Registry.discover()
    try:
        suite = registry.create(Kind.TASK_SUITE, "paper")
    except Exception:  # noqa: BLE001 - the task suite is another distribution
        pytest.skip("the paper task suite (caster-tasks) is not installed")
    task = suite.load("stack_bowl")
    q, g = (np.asarray(a, float) for a in suite.reference("stack_bowl"))
    results = []
    for threads in (1, 2):
        simulator = make_simulator(task.scene, sleep=True, num_threads=threads)
        results += [simulator.rollout(np.stack([q, q]), np.stack([g, g]), task.clock.fps) for _ in range(2)]
    first = results[0].object_poses[0]
    for batch in results:
        for row in batch.object_poses:
            np.testing.assert_array_equal(row, first)
