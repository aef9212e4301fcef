import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, quat_from_rotvec, quat_to_matrix
from caster_core.grasps import (
    FINGER_CLEARANCE_M,
    PANDA_MAX_OPENING_M,
    RIM_DEPTH_M,
    choose_grasp,
    grasp_candidates,
    gripper_max_opening_m,
)
from caster_core.kinematics import RobotKinematics
from caster_core.scene import (
    BasketShape,
    BowlShape,
    BoxShape,
    BucketShape,
    CylinderShape,
    HingeSpec,
    MeshShape,
    ObjectSpec,
    PanShape,
    ParticleGroup,
    SceneSpec,
    SphereShape,
)
from caster_core.testing.fixtures import tiny_scene
from caster_core.trajectory import TrajectoryParameterization


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics.load("panda")


def obj(name, shape, position, rotvec=(0.0, 0.0, 0.0)):
    q = quat_from_rotvec(np.asarray(rotvec, float))
    return ObjectSpec(name=name, shape=shape, pose=(*position, *(float(v) for v in q)))


def tcp_axes_W(X_WO, X_OT):
    """Columns x, y (closing) and z (approach) of the TCP in W."""
    return quat_to_matrix(compose_poses(np.asarray(X_WO, float), X_OT)[3:])


def test_panda_opening_comes_from_the_robot_description(kin):
    assert gripper_max_opening_m(kin) == pytest.approx(0.08)
    assert gripper_max_opening_m(None) == PANDA_MAX_OPENING_M


def test_a_4cm_box_is_grasped_at_its_centre_from_above():
    box = obj("box", BoxShape(type="box", size=(0.04, 0.04, 0.04)), (0.5, 0.0, 0.02))
    candidates = grasp_candidates(box)
    assert len(candidates) == 4  # across x and across y, each in both directions
    best = candidates[0]
    assert best.kind == "top"
    assert best.width_m == pytest.approx(0.04)
    np.testing.assert_allclose(best.X_OT[:3], [0.0, 0.0, 0.0], atol=1e-12)  # half the height: the centre
    assert best.depth_m == pytest.approx(0.02)
    np.testing.assert_allclose(best.approach_W, [0.0, 0.0, -1.0], atol=1e-12)
    R = tcp_axes_W(box.pose, best.X_OT)
    assert abs(R[2, 1]) < 1e-12  # closing horizontally
    assert np.linalg.det(R) == pytest.approx(1.0)
    # narrow, top-down, centred: 0.4 (1 - 0.04/0.07) + 0.4 + 0.2
    assert best.score == pytest.approx(0.4 * (1 - 0.04 / (0.08 - 2 * FINGER_CLEARANCE_M)) + 0.6)


def test_a_long_box_is_only_grasped_across_its_narrow_side():
    box = obj("bar", BoxShape(type="box", size=(0.04, 0.10, 0.06)), (0.5, 0.0, 0.03))
    candidates = grasp_candidates(box)
    assert {round(c.width_m, 6) for c in candidates} == {0.04}
    for c in candidates:
        closing = tcp_axes_W(box.pose, c.X_OT)[:, 1]
        np.testing.assert_allclose(np.abs(closing), [1.0, 0.0, 0.0], atol=1e-12)
        assert c.X_OT[2] == pytest.approx(0.03 - 0.025)  # 2.5 cm below the top of a 6 cm box


def test_too_wide_objects_have_no_grasp_and_choose_grasp_says_so(kin):
    wide = obj("crate", BoxShape(type="box", size=(0.09, 0.09, 0.05)), (0.5, 0.0, 0.025))
    assert grasp_candidates(wide) == ()
    with pytest.raises(BadInputError, match="fits the gripper"):
        choose_grasp(SceneSpec(objects=(wide,)), "crate", None, kin)


def test_a_box_on_its_side_is_still_grasped_from_above():
    box = obj("box", BoxShape(type="box", size=(0.04, 0.06, 0.03)), (0.5, 0.0, 0.03), rotvec=(math.pi / 2, 0.0, 0.0))
    best = grasp_candidates(box)[0]
    np.testing.assert_allclose(best.approach_W, [0.0, 0.0, -1.0], atol=1e-9)
    # The object's y (6 cm) now points up: the TCP goes 2.5 cm below its top, across x (4 cm).
    np.testing.assert_allclose(compose_poses(np.asarray(box.pose), best.X_OT)[:3], [0.5, 0.0, 0.035], atol=1e-9)
    assert best.width_m == pytest.approx(0.03)  # the narrowest horizontal side is the object's z


def test_standing_cylinder_all_around_and_lying_cylinder_across_its_axis():
    standing = obj("can", CylinderShape(type="cylinder", radius=0.03, height=0.1), (0.5, 0.0, 0.05))
    candidates = grasp_candidates(standing)
    assert len(candidates) == 12 and all(c.width_m == pytest.approx(0.06) for c in candidates)
    np.testing.assert_allclose(candidates[0].X_OT[:3], [0.0, 0.0, 0.025], atol=1e-12)
    lying = obj("rod", CylinderShape(type="cylinder", radius=0.015, height=0.15), (0.5, 0.0, 0.015), rotvec=(0.0, math.pi / 2, 0.0))
    best = grasp_candidates(lying)[0]
    np.testing.assert_allclose(best.approach_W, [0.0, 0.0, -1.0], atol=1e-9)
    closing = tcp_axes_W(lying.pose, best.X_OT)[:, 1]
    axis_W = quat_to_matrix(np.asarray(lying.pose[3:]))[:, 2]
    assert abs(np.dot(closing, axis_W)) < 1e-9  # across the axis
    assert best.width_m == pytest.approx(0.03)  # at the axis' height: the full diameter
    np.testing.assert_allclose(compose_poses(np.asarray(lying.pose), best.X_OT)[:3], [0.5, 0.0, 0.015], atol=1e-9)


def test_a_sphere_is_held_below_its_top_with_the_chord_as_width():
    ball = obj("ball", SphereShape(type="sphere", radius=0.03), (0.5, 0.0, 0.03))
    best = grasp_candidates(ball)[0]
    assert best.depth_m == pytest.approx(0.025)
    assert best.width_m == pytest.approx(2 * math.sqrt(0.03**2 - 0.005**2))


def test_small_objects_keep_the_pads_off_the_table():
    chip = obj("chip", BoxShape(type="box", size=(0.03, 0.03, 0.015)), (0.5, 0.0, 0.0075))
    best = grasp_candidates(chip)[0]
    tcp_z = compose_poses(np.asarray(chip.pose), best.X_OT)[2]
    assert tcp_z == pytest.approx(0.0095 + 0.003)  # the pad tips 3 mm above the table
    on_a_stand = obj("chip", BoxShape(type="box", size=(0.03, 0.03, 0.015)), (0.5, 0.0, 0.1075))
    np.testing.assert_allclose(grasp_candidates(on_a_stand)[0].X_OT, best.X_OT, atol=1e-12)  # above what it stands on


def test_containers_are_held_by_the_rim_and_a_pan_also_by_its_handle():
    bowl = obj("bowl", BowlShape(type="bowl", radius=0.08, height=0.06, thickness=0.004), (0.5, 0.0, 0.03))
    candidates = grasp_candidates(bowl)
    assert len(candidates) == 8 and {c.kind for c in candidates} == {"rim"}
    for c in candidates:
        assert c.width_m == pytest.approx(0.004)
        assert math.hypot(c.X_OT[0], c.X_OT[1]) == pytest.approx(0.078)
        assert c.X_OT[2] == pytest.approx(0.03 - RIM_DEPTH_M)
        closing = tcp_axes_W(bowl.pose, c.X_OT)[:, 1]
        radial = np.array([c.X_OT[0], c.X_OT[1], 0.0]) / 0.078
        assert abs(np.dot(closing, radial)) == pytest.approx(1.0)
    pan = obj("pan", PanShape(type="pan", radius=0.1, wall_height=0.04, handle_length=0.12), (0.5, 0.0, 0.02))
    kinds = [c.kind for c in grasp_candidates(pan)]
    assert "handle" in kinds and "rim" in kinds
    basket = obj("basket", BasketShape(type="basket", inner_size=(0.2, 0.15, 0.08)), (0.5, 0.0, 0.0425))
    assert len(grasp_candidates(basket)) == 4


def test_meshes_use_their_bounding_box(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.box(extents=(0.03, 0.05, 0.04))
    mesh.apply_translation((0.01, 0.0, 0.02))  # the file's origin sits at the bottom, off-centre
    path = tmp_path / "part.stl"
    mesh.export(path)
    part = obj("part", MeshShape(type="mesh", path=path), (0.5, 0.0, 0.0))
    best = grasp_candidates(part)[0]
    assert best.width_m == pytest.approx(0.03)
    np.testing.assert_allclose(best.X_OT[:3], [0.01, 0.0, 0.02], atol=1e-9)  # the box centre, half height


def test_choose_grasp_on_the_tiny_block_is_top_down_reachable_and_keeps_the_wrist(kin):
    scene = tiny_scene()
    choice = choose_grasp(scene, "block", None, kin)
    assert choice.collision_free and choice.reachable_at_start and choice.reachable_along_path
    np.testing.assert_allclose(choice.X_WT_grasp[:3], [0.45, -0.10, 0.025], atol=1e-9)
    np.testing.assert_allclose(choice.X_WT_pregrasp[:3], [0.45, -0.10, 0.125], atol=1e-9)
    # The TCP keeps the home orientation (x along W's x) rather than turning the wrist.
    np.testing.assert_allclose(np.abs(choice.X_WT_grasp[3:]), [0.0, 1.0, 0.0, 0.0], atol=1e-9)
    again = choose_grasp(scene, "block", None, kin)
    np.testing.assert_array_equal(again.X_OT, choice.X_OT)


def test_choose_grasp_avoids_a_neighbour_beside_the_fingers(kin):
    block = obj("block", BoxShape(type="box", size=(0.04, 0.04, 0.04)), (0.5, 0.0, 0.02))
    # 1.5 cm beside the block along y, lower than the palm at the grasp (6 cm up)
    wall = obj("wall", BoxShape(type="box", size=(0.2, 0.02, 0.05)), (0.5, 0.045, 0.025))
    choice = choose_grasp(SceneSpec(objects=(block, wall)), "block", None, kin)
    assert choice.num_collision_free < choice.num_candidates
    closing = quat_to_matrix(choice.X_WT_grasp[3:])[:, 1]
    np.testing.assert_allclose(np.abs(closing), [1.0, 0.0, 0.0], atol=1e-9)  # the fingers go in along x


def test_choose_grasp_follows_the_path_and_the_bounds(kin):
    scene = tiny_scene()
    start = np.array([0.45, -0.10, 0.025, 1.0, 0.0, 0.0, 0.0])
    turned = np.array([0.45, 0.10, 0.2, *quat_from_rotvec(np.array([0.0, 0.0, 1.2]))])
    param = TrajectoryParameterization.over_table(12, table_center_xy=scene.table.center, table_size_xy=scene.table.size)
    choice = choose_grasp(scene, "block", np.stack([start, turned]), kin, parameterization=param)
    assert choice.within_bounds and choice.reachable_along_path


def test_choose_grasp_reports_unreachable_objects(kin):
    far = obj("far", BoxShape(type="box", size=(0.04, 0.04, 0.04)), (1.6, 0.0, 0.02))
    with pytest.raises(BadInputError, match="reachable"):
        choose_grasp(SceneSpec(objects=(far,)), "far", None, kin)
    with pytest.raises(BadInputError, match="no object named"):
        choose_grasp(tiny_scene(), "banana", None, kin)


def test_a_cup_is_held_from_outside_because_its_rim_leaves_no_room_for_the_inner_finger(kin):
    cup = obj("cup", BucketShape(type="bucket", radius_top=0.033, radius_bottom=0.029, height=0.09, thickness=0.003),
              (0.5, -0.12, 0.045))
    kinds = {c.kind for c in grasp_candidates(cup)}
    assert kinds == {"rim", "top", "side"}
    choice = choose_grasp(SceneSpec(objects=(cup,)), "cup", None, kin)
    assert choice.candidate.kind == "top"
    assert choice.candidate.width_m == pytest.approx(0.066)  # the rim, the widest the fingers pass
    np.testing.assert_allclose(choice.X_WT_grasp[:3], [0.5, -0.12, 0.09 - 0.025], atol=1e-9)


def full_cup_scene(cup_xy=(0.5, -0.12)):
    cup = obj("cup", BucketShape(type="bucket", radius_top=0.033, radius_bottom=0.029, height=0.09, thickness=0.003),
              (*cup_xy, 0.045))
    return SceneSpec(objects=(cup,), particles=(ParticleGroup(name="water", count=4, radius=0.01, inside="cup"),))


def test_a_cup_holding_water_is_held_from_the_side_with_its_mouth_free(kin):
    choice = choose_grasp(full_cup_scene(), "cup", None, kin)
    assert choice.candidate.kind == "side"
    axes = quat_to_matrix(choice.X_WT_grasp[3:])
    assert abs(axes[2, 2]) < 1e-9 and abs(axes[2, 1]) < 1e-9  # level approach, fingers closing level
    assert choice.X_WT_grasp[2] == pytest.approx(0.045)  # at the cup's centre
    # The TCP is just past the axis, the palm clear of the wall, the pads across the widest chord.
    assert 0.0 < float(np.linalg.norm(choice.X_OT[:2])) <= 0.01
    assert choice.candidate.width_m == pytest.approx(2 * 0.031, abs=1e-3)


def test_a_pour_is_held_so_the_hand_is_above_the_tilted_vessel(kin):
    """Tilting the cup by 2 rad towards +y: the hand comes in along +y, from the side away
    from where it pours, and ends above the cup, out of the stream."""
    scene = full_cup_scene()
    start = np.array([0.5, -0.12, 0.045, 1.0, 0.0, 0.0, 0.0])
    path = np.repeat(start[None], 30, axis=0)
    path[:, 2] += np.linspace(0.0, 0.12, 30)
    angles = np.clip(np.linspace(-1.0, 2.0, 30), 0.0, 2.0)
    path[:, 3:] = quat_from_rotvec(np.outer(angles, [-1.0, 0.0, 0.0]))  # about -x: the mouth turns to +y
    choice = choose_grasp(scene, "cup", path, kin)
    assert choice.candidate.kind == "side" and choice.reachable_along_path
    approach = choice.candidate.approach_W
    assert approach[1] > 0.85  # along +y, the direction of the pour
    tilted_tcp = compose_poses(path[-1], choice.X_OT)
    assert quat_to_matrix(tilted_tcp[3:])[2, 2] < -0.8  # at full tilt the approach points down: the hand is on top


def test_the_hand_carried_along_the_path_keeps_clear_of_other_objects(kin):
    """A block slid up to a wall: fingers closing towards the wall would go through it at the
    end, so the grasp closes along the wall instead (without the wall it closes the other way,
    with no turn of the wrist)."""
    block = obj("block", BoxShape(type="box", size=(0.04, 0.04, 0.04)), (0.5, -0.1, 0.02))
    wall = obj("wall", BoxShape(type="box", size=(0.3, 0.02, 0.03)), (0.5, 0.07, 0.015))  # below the palm
    path = np.repeat(np.array([[0.5, -0.1, 0.02, 1.0, 0.0, 0.0, 0.0]]), 20, axis=0)
    path[:, 1] = np.linspace(-0.1, 0.035, 20)
    path[1:-1, 2] += 0.05 * np.sin(np.linspace(0.0, math.pi, 20))[1:-1]
    free = choose_grasp(SceneSpec(objects=(block,)), "block", path, kin)
    assert abs(tcp_axes_W(path[0], free.X_OT)[1, 1]) > 0.99  # on its own: closing along y
    beside = choose_grasp(SceneSpec(objects=(block, wall)), "block", path, kin)
    assert abs(tcp_axes_W(path[0], beside.X_OT)[0, 1]) > 0.99  # by the wall: closing along x


def test_a_lid_too_wide_to_hold_is_picked_by_its_knob(kin):
    lid = obj("lid", CylinderShape(type="cylinder", radius=0.08, height=0.01), (0.45, -0.13, 0.005))
    knob = ObjectSpec(name="knob", shape=BoxShape(type="box", size=(0.04, 0.025, 0.035)),
                      pose=(0.45, -0.13, 0.0275, 1.0, 0.0, 0.0, 0.0),
                      attached=HingeSpec(parent="lid", axis=(1.0, 0.0, 0.0), anchor=(0.0, 0.0, 0.005), range_rad=(-0.01, 0.01)))
    scene = SceneSpec(objects=(lid, knob))
    assert grasp_candidates(lid) == ()
    choice = choose_grasp(scene, "lid", None, kin)
    assert choice.candidate.part == "knob"
    assert choice.candidate.width_m == pytest.approx(0.025)
    # At the knob's centre (half its height, 1.75 cm below its top); X_OT is in the lid's frame.
    np.testing.assert_allclose(choice.X_WT_grasp[:3], [0.45, -0.13, 0.045 - 0.0175], atol=1e-9)
    np.testing.assert_allclose(choice.X_OT[:3], [0.0, 0.0, 0.045 - 0.0175 - 0.005], atol=1e-9)
