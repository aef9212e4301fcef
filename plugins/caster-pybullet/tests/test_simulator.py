"""Options, snapshots, batching over processes, hinges, mass properties, odd shapes and cameras."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.errors import BadInputError, ConfigError
from caster_core.geometry import quat_angle
from caster_core.scene import EllipsoidShape, HingeSpec, IntrinsicsSpec
from caster_core.shapes import GeomPart
from caster_core.specs import BoxShape, CameraSpec, CylinderShape, ObjectSpec, SceneSpec
from caster_core.testing.contracts.simulator import _targets
from caster_core.testing.fixtures import tiny_scene
from caster_pybullet.plan import build_plan, mass_properties
from caster_pybullet.simulator import PybulletSimulator
from caster_pybullet.specs import PYBULLET, PybulletConfig

FPS = 24.0


@pytest.mark.parametrize("option", ["impratio", "integrator", "sleep", "arm_kp", "num_threads"])
def test_a_mujoco_only_option_is_a_clear_error(option: str) -> None:
    with pytest.raises(ConfigError) as info:
        PYBULLET.validate_config({option: 1})
    assert option in info.value.message and "mujoco" in info.value.message
    assert info.value.hint


def test_an_unknown_option_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="finger_frction"):
        PYBULLET.validate_config({"finger_frction": 1.0})


def test_rows_in_worker_processes_equal_rows_in_process(make_simulator) -> None:
    joints, gripper = _targets(7, batch=3, seed=4)
    spread = make_simulator(tiny_scene(), num_processes=2).rollout(joints, gripper, FPS)
    alone = make_simulator(tiny_scene(), num_processes=1).rollout(joints, gripper, FPS)
    for name in ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin"):
        assert np.array_equal(getattr(spread, name), getattr(alone, name)), name


def test_snapshots_are_checked(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    with pytest.raises(BadInputError, match="not a pybullet simulator snapshot"):
        simulator.restore(b"not a snapshot")
    other = make_simulator(tiny_scene(), finger_friction=1.0)
    with pytest.raises(BadInputError, match="another config"):
        other.restore(simulator.snapshot())


def test_frames_shorter_than_a_step_are_a_clear_error(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    joints, gripper = _targets(7, batch=1)
    with pytest.raises(BadInputError, match="shorter than the physics step"):
        simulator.rollout(joints, gripper, 1000.0)


def _lid_scene(initial_rad: float) -> SceneSpec:
    box = ObjectSpec(name="box", shape=BoxShape(type="box", size=(0.12, 0.12, 0.06)), pose=(0.5, 0.0, 0.03, 1, 0, 0, 0),
                     mass_kg=0.5, fixed=True)
    lid = ObjectSpec(name="lid", shape=BoxShape(type="box", size=(0.12, 0.12, 0.01)), pose=(0.5, 0.0, 0.065, 1, 0, 0, 0),
                     mass_kg=0.1, attached=HingeSpec(parent="box", axis=(0, 1, 0), anchor=(-0.06, 0.0, 0.03),
                                                     range_rad=(-1.7, 0.0), initial_rad=initial_rad, damping=0.01))
    return SceneSpec(objects=(box, lid))


def test_a_hinged_lid_falls_shut_about_its_hinge(make_simulator) -> None:
    simulator = make_simulator(_lid_scene(-1.2))
    assert simulator.object_names == ("lid",)
    home = simulator.plan.robot.home
    result = simulator.rollout(np.repeat(home[None, None], 48, axis=1), np.zeros((1, 48)), FPS)
    assert not result.unstable[0]
    lid = result.object_poses[0, :, 0]
    assert lid[0, 2] > 0.09, "the lid should start open, standing up"
    np.testing.assert_allclose(lid[-1, :3], [0.5, 0.0, 0.065], atol=0.004)  # shut, resting on the box
    assert quat_angle(lid[-1, 3:], np.array([1.0, 0.0, 0.0, 0.0])) < 0.05
    hinge_line = np.array([0.44, 0.0, 0.06])
    distance = np.linalg.norm((lid[:, [0, 2]] - hinge_line[[0, 2]]), axis=1)
    assert np.ptp(distance) < 0.003, "the lid's centre must keep its distance from the hinge line"


def test_mass_properties_of_two_boxes() -> None:
    parts = (GeomPart("box", (0.1, 0.1, 0.1), (0.05, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)),
             GeomPart("box", (0.1, 0.1, 0.1), (-0.05, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)))
    X_LI, moments = mass_properties(parts, 2.0, np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(X_LI[:3], 0.0, atol=1e-12)
    # one 0.2 x 0.1 x 0.1 box of 2 kg: (b^2 + c^2) m / 12 ...
    expected = sorted([2.0 * (0.01 + 0.01) / 12, 2.0 * (0.04 + 0.01) / 12, 2.0 * (0.04 + 0.01) / 12])
    np.testing.assert_allclose(moments, expected, rtol=1e-9)


def test_an_ellipsoid_rests_where_the_scene_puts_it(make_simulator) -> None:
    egg = ObjectSpec(name="egg", shape=EllipsoidShape(type="ellipsoid", radii=(0.03, 0.02, 0.025)),
                     pose=(0.5, 0.1, 0.025, 1, 0, 0, 0), mass_kg=0.05)
    simulator = make_simulator(SceneSpec(objects=(egg,)))
    plan = build_plan(simulator._scene)
    assert plan.bodies[0].links[0].parts[0].kind == "mesh"  # Bullet has no ellipsoid: a convex hull of its surface
    home = simulator.plan.robot.home
    result = simulator.rollout(np.repeat(home[None, None], 24, axis=1), np.zeros((1, 24)), FPS)
    np.testing.assert_allclose(result.object_poses[0, -1, 0, :3], [0.5, 0.1, 0.025], atol=0.002)


def test_depth_lands_on_the_object_and_segmentation_names_it(make_simulator) -> None:
    """A pinhole camera with an off-centre principal point straight above the block: the
    block's pixels back-project onto its top face."""
    camera = CameraSpec(name="top", width=80, height=60, pose=(0.45, -0.10, 0.60, 0.0, 1.0, 0.0, 0.0),
                        pinhole=IntrinsicsSpec(fx=70.0, fy=70.0, cx=30.0, cy=36.0))
    scene = tiny_scene().model_copy(update={"cameras": (camera,)})
    simulator = make_simulator(scene)
    observation = simulator.render("top")
    label = next(k for k, v in observation.labels.items() if v == "block")
    rows, cols = np.nonzero(observation.segmentation == label)
    assert rows.size > 20
    # the block is straight below the camera centre: it images around the principal point
    assert abs(cols.mean() - 30.0) < 2.0 and abs(rows.mean() - 36.0) < 2.0
    depth = observation.depth[rows, cols]
    np.testing.assert_allclose(np.median(depth), 0.60 - 0.05, atol=0.005)
    assert observation.depth[observation.segmentation == 0].max() > 0.6  # the table and floor, farther
    with pytest.raises(BadInputError, match="no camera 'side'"):
        simulator.render("side")


def test_render_poses_moves_only_the_movable_objects(make_simulator) -> None:
    scene = tiny_scene()
    fixture = ObjectSpec(name="post", shape=CylinderShape(type="cylinder", radius=0.02, height=0.1),
                         pose=(0.55, -0.1, 0.05, 1, 0, 0, 0), fixed=True)
    scene = scene.model_copy(update={"objects": (*scene.objects, fixture)})
    simulator = make_simulator(scene)
    poses = np.array([[list(o.pose) for o in scene.objects if not o.fixed]] * 2)
    poses[1, 0, 1] += 0.3  # the block leaves the picture's left part
    rgb, depth, segmentation = simulator.render_poses("front", poses, None)
    post = next(k for k, v in simulator.render("front").labels.items() if v == "post")
    assert np.array_equal(segmentation[0] == post, segmentation[1] == post)
    assert not np.array_equal(rgb[0], rgb[1])


def test_the_state_is_only_changed_by_load_and_restore(make_simulator) -> None:
    simulator = make_simulator(tiny_scene())
    before = simulator.state
    joints, gripper = _targets(7, batch=2)
    simulator.rollout(joints, gripper, FPS)
    simulator.render("front")
    assert np.array_equal(before, simulator.state)
    assert isinstance(PybulletSimulator(PybulletConfig()).object_names, tuple)
