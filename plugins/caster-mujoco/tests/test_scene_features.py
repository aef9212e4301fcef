"""Scene features beyond primitives: containers, meshes, fixtures, hinges, textures and exact
cameras."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from caster_core.errors import MissingFileError
from caster_core.geometry import matrix_to_pose, quat_angle
from caster_core.scene import (
    BasketShape,
    BowlShape,
    BoxShape,
    CameraSpec,
    HingeSpec,
    ImageTexture,
    IntrinsicsSpec,
    MeshShape,
    ObjectSpec,
    PanShape,
    ProceduralTexture,
    SceneSpec,
    SphereShape,
    initial_poses,
)
from caster_core.testing.synthetic import back_project

FPS = 24.0


def hold(simulator, frames: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tile(simulator.built.robot.home, (1, frames, 1)), np.zeros((1, frames))


def test_containers_are_hollow(make_simulator) -> None:
    """A ball dropped into a basket comes to rest on the basket's floor, between its walls."""
    objects = (
        ObjectSpec(name="pan", shape=PanShape(type="pan", radius=0.1, wall_height=0.04, handle_length=0.1),
                   pose=(0.45, 0.2, 0.02, 1, 0, 0, 0), mass_kg=0.8),
        ObjectSpec(name="bowl", shape=BowlShape(type="bowl", radius=0.08, height=0.06), pose=(0.45, -0.2, 0.03, 1, 0, 0, 0)),
        ObjectSpec(name="basket", shape=BasketShape(type="basket", inner_size=(0.12, 0.12, 0.06), wall_thickness=0.005),
                   pose=(0.7, 0.0, 0.0325, 1, 0, 0, 0), mass_kg=0.5),
        ObjectSpec(name="ball", shape=SphereShape(type="sphere", radius=0.02), pose=(0.7, 0.0, 0.2, 1, 0, 0, 0), mass_kg=0.05),
    )
    simulator = make_simulator(SceneSpec(objects=objects))
    result = simulator.rollout(*hold(simulator, 24), FPS)
    assert not result.unstable[0]
    final = dict(zip(result.object_names, result.object_poses[0, -1]))
    np.testing.assert_allclose(final["ball"][:3], [0.7, 0.0, 0.005 + 0.02], atol=2e-3)
    for name in ("pan", "bowl", "basket"):  # they rest where they stand
        np.testing.assert_allclose(final[name][:3], dict((o.name, o.pose[:3]) for o in objects)[name], atol=2e-3)


def test_convex_decomposed_mesh_rests_with_its_mass(make_simulator, tmp_path) -> None:
    # An L-shaped block: two boxes, concave where they meet.
    mesh = trimesh.util.concatenate([trimesh.creation.box((0.12, 0.04, 0.03)),
                                     trimesh.creation.box((0.04, 0.04, 0.06), trimesh.transformations.translation_matrix([0.04, 0, 0.045]))])
    path = tmp_path / "ell.stl"
    mesh.export(path)
    ell = ObjectSpec(name="ell", shape=MeshShape(type="mesh", path=path, convex_decomposition=True, resolution=24),
                     pose=(0.5, -0.2, 0.015, 1, 0, 0, 0), mass_kg=0.25)
    simulator = make_simulator(SceneSpec(objects=(ell,)))
    model = simulator.model
    body = model.body("object/ell").id
    assert (model.geom_bodyid == body).sum() >= 2, "the decomposition should give several convex parts"
    assert model.body_mass[body] == pytest.approx(0.25)
    result = simulator.rollout(*hold(simulator, 12), FPS)
    np.testing.assert_allclose(result.object_poses[0, -1, 0, :3], ell.pose[:3], atol=2e-3)
    with pytest.raises(MissingFileError):
        make_simulator(SceneSpec(objects=(ell.model_copy(update={"shape": ell.shape.model_copy(update={"path": tmp_path / "no.stl"})}),)))


def lid_scene(initial_rad: float) -> SceneSpec:
    """A fixed box with a lid hinged along its back (x = 0.4) edge; positive angles open it."""
    base = ObjectSpec(name="base", shape=BoxShape(type="box", size=(0.2, 0.2, 0.1)), pose=(0.5, 0.25, 0.05, 1, 0, 0, 0), fixed=True)
    lid = ObjectSpec(
        name="lid", shape=BoxShape(type="box", size=(0.2, 0.2, 0.01)), pose=(0.5, 0.25, 0.105, 1, 0, 0, 0), mass_kg=0.2,
        attached=HingeSpec(parent="base", axis=(0.0, -1.0, 0.0), anchor=(-0.1, 0.0, 0.05), range_rad=(0.0, 1.5),
                           initial_rad=initial_rad, damping=0.02),
    )
    return SceneSpec(objects=(base, lid))


def test_hinged_lid_starts_open_and_falls_shut(make_simulator) -> None:
    scene = lid_scene(1.2)
    simulator = make_simulator(scene)
    assert simulator.object_names == ("lid",)
    result = simulator.rollout(*hold(simulator, 36), FPS)
    assert not result.unstable[0]
    lid = result.object_poses[0, :, 0]
    opened = matrix_to_pose(initial_poses(scene)["lid"])
    shut = np.asarray(scene.objects[1].pose)
    # Frame 0 (42 ms in) is still close to the initial angle; gravity then closes it on its range limit.
    assert np.linalg.norm(lid[0, :3] - opened[:3]) < 0.01 and quat_angle(lid[0, 3:], opened[3:]) < 0.1
    assert np.linalg.norm(lid[-1, :3] - shut[:3]) < 0.005 and quat_angle(lid[-1, 3:], shut[3:]) < 0.03
    # On the way the lid turns about the hinge: its centre keeps 0.1 m (half its length, plus
    # the 5 mm from the hinge line to its mid-plane) from the hinge line y-axis at x = 0.4, z = 0.1.
    radius = np.hypot(lid[:, 0] - 0.4, lid[:, 2] - 0.1)
    np.testing.assert_allclose(radius, np.hypot(0.1, 0.005), atol=1e-3)


def test_textures_render_their_colours(make_simulator, tmp_path) -> None:
    import cv2

    image = np.zeros((32, 32, 3), np.uint8)
    image[:, :16] = (0, 200, 0)  # green | blue halves, RGB
    image[:, 16:] = (0, 0, 200)
    cv2.imwrite(str(tmp_path / "halves.png"), image[..., ::-1])
    checker = ProceduralTexture(type="checker", colors=((1, 0, 0, 1), (1, 1, 1, 1)), period_m=0.02)
    objects = (
        ObjectSpec(name="checked", shape=BoxShape(type="box", size=(0.1, 0.1, 0.1)), pose=(0.5, -0.1, 0.05, 1, 0, 0, 0),
                   texture=checker),
        ObjectSpec(name="imaged", shape=BoxShape(type="box", size=(0.1, 0.1, 0.1)), pose=(0.5, 0.1, 0.05, 1, 0, 0, 0),
                   texture=ImageTexture(type="image", path=tmp_path / "halves.png", period_m=0.1)),
    )
    camera = CameraSpec(name="top", width=160, height=120, position=(0.5, 0.0, 0.8), look_at=(0.5, 0.0, 0.0))
    observation = make_simulator(SceneSpec(objects=objects, cameras=(camera,))).render("top")
    rgb = observation.rgb.astype(int)
    checked = rgb[observation.segmentation == 1]
    reddish = (checked[:, 0] > 120) & (checked[:, 1] < 90)
    whitish = checked.min(axis=1) > 150
    assert reddish.mean() > 0.2 and whitish.mean() > 0.2, "both checker colours should show"
    imaged = rgb[observation.segmentation == 2]
    assert ((imaged[:, 1] > 100) & (imaged[:, 2] < 80)).mean() > 0.2 and ((imaged[:, 2] > 100) & (imaged[:, 1] < 80)).mean() > 0.2
    missing = objects[1].model_copy(update={"texture": ImageTexture(type="image", path=tmp_path / "nope.png")})
    with pytest.raises(MissingFileError):
        make_simulator(SceneSpec(objects=(missing,)))


@pytest.mark.parametrize("form", ["pinhole", "pose"])
def test_exact_cameras_project_like_their_intrinsics(make_simulator, form: str) -> None:
    block = ObjectSpec(name="block", shape=BoxShape(type="box", size=(0.06, 0.08, 0.05)), pose=(0.55, 0.05, 0.025, 1, 0, 0, 0))
    if form == "pinhole":  # off-centre principal point, non-square pixels
        camera = CameraSpec(name="cam", width=160, height=120, position=(1.1, 0.2, 0.5), look_at=(0.5, 0.0, 0.0),
                            pinhole=IntrinsicsSpec(fx=150.0, fy=135.0, cx=70.0, cy=66.0))
    else:  # an exact pose looking straight down, turned 30 degrees about the optical axis
        c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.0, -1.0, -1.0])
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R, (0.55, 0.05, 0.7)
        camera = CameraSpec(name="cam", width=160, height=120, fovy_deg=50.0, pose=tuple(matrix_to_pose(X)))
    observation = make_simulator(SceneSpec(objects=(block,), cameras=(camera,))).render("cam")
    assert observation.intrinsics == camera.intrinsics()
    np.testing.assert_allclose(observation.X_WC, camera.X_WC())
    ys, xs = np.nonzero(observation.segmentation == 1)
    assert len(xs) > 20
    points = back_project(np.stack([xs, ys], axis=1) + 0.5, observation.depth[ys, xs], observation.intrinsics, observation.X_WC)
    excess = np.abs(points - np.array(block.pose[:3])) - np.array(block.shape.size) / 2
    assert excess.max() < 2e-3, f"back-projected block pixels fall {excess.max() * 1e3:.1f} mm outside the block"
