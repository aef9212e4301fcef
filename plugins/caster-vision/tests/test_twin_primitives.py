"""primitives: contracts, and scenes rebuilt from a MuJoCo picture (a turned box, a can, a
bucket, a basket, a cube on a board), clean and with sensor noise, the mesh fallback and
clear errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import BadInputError, CasterError
from caster_core.geometry import quat_from_rotvec, quat_to_matrix
from caster_core.registry import Registry
from caster_core.scene import (
    BasketShape,
    BoxShape,
    BucketShape,
    CameraSpec,
    CylinderShape,
    ObjectSpec,
    SceneSpec,
    check_scene,
)
from caster_core.sensor_noise import SensorNoise, degrade
from caster_core.shapes import object_aabb
from caster_core.specs import SceneSpec as SceneSpecType
from caster_core.testing import parametrize_with_contracts
from caster_core.types import Observation
from caster_vision.specs import PRIMITIVES, PrimitivesConfig
from caster_vision.twin.primitives import PrimitivesTwinBuilder

BOX_YAW_DEG = 30.0
POSITION_TOLERANCE_M = 0.005
"""Largest error (m) of a built object's origin on the clean 320x240 picture (seen errors: 1 to 3 mm)."""
NOISY_POSITION_TOLERANCE_M = 0.008
"""The same under ``SensorNoise()`` (seen: 1 to 4 mm)."""


def _yaw(deg: float) -> tuple[float, float, float, float]:
    return tuple(float(v) for v in quat_from_rotvec([0.0, 0.0, math.radians(deg)]))


def _scene() -> SceneSpec:
    return SceneSpec(
        objects=(
            ObjectSpec(name="box", shape=BoxShape(type="box", size=(0.08, 0.05, 0.04)), pose=(0.62, -0.16, 0.02, *_yaw(BOX_YAW_DEG)),
                       rgba=(0.8, 0.2, 0.2, 1.0)),
            ObjectSpec(name="can", shape=CylinderShape(type="cylinder", radius=0.035, height=0.1), pose=(0.60, 0.12, 0.05, 1, 0, 0, 0),
                       rgba=(0.2, 0.4, 0.8, 1.0)),
            ObjectSpec(name="pail", shape=BucketShape(type="bucket", radius_top=0.06, radius_bottom=0.05, height=0.08),
                       pose=(0.40, 0.15, 0.04, 1, 0, 0, 0), rgba=(0.2, 0.7, 0.3, 1.0)),
            ObjectSpec(name="crate", shape=BasketShape(type="basket", inner_size=(0.12, 0.10, 0.05), wall_thickness=0.005),
                       pose=(0.38, -0.15, 0.0275, 1, 0, 0, 0), rgba=(0.6, 0.4, 0.2, 1.0)),
            ObjectSpec(name="board", shape=BoxShape(type="box", size=(0.16, 0.14, 0.01)), pose=(0.50, 0.0, 0.005, 1, 0, 0, 0),
                       rgba=(0.95, 0.95, 0.95, 1.0)),
            ObjectSpec(name="cube", shape=BoxShape(type="box", size=(0.04, 0.04, 0.04)), pose=(0.50, 0.0, 0.03, 1, 0, 0, 0),
                       rgba=(0.9, 0.8, 0.2, 1.0)),
        ),
        cameras=(CameraSpec(name="front", width=320, height=240, position=(1.0, 0.0, 0.62), look_at=(0.5, 0.0, 0.02)),),
    )


@parametrize_with_contracts(PRIMITIVES)
def test_primitives_contract(contract) -> None:
    contract()


@pytest.fixture(scope="module")
def picture() -> tuple[Observation, dict[str, np.ndarray]]:
    simulator = Registry.discover().create("simulator", "mujoco")
    simulator.load(_scene())
    observation = simulator.render("front")
    assert observation.segmentation is not None
    return observation, {name: observation.segmentation == index for index, name in observation.labels.items()}


@pytest.fixture(scope="module")
def built(picture) -> SceneSpecType:
    return PrimitivesTwinBuilder().build(*picture)


@pytest.fixture(scope="module")
def built_noisy(picture) -> SceneSpecType:
    observation, masks = picture
    return PrimitivesTwinBuilder().build(degrade(observation, SensorNoise(), seed=0), masks)


def _error_m(built: SceneSpecType, name: str) -> float:
    return float(np.linalg.norm(np.subtract(built.object(name).pose[:3], _scene().object(name).pose[:3])))


def _yaw_deg(pose: tuple[float, ...]) -> float:
    R = quat_to_matrix(np.asarray(pose[3:]))
    return math.degrees(math.atan2(R[1, 0], R[0, 0]))


def test_a_turned_box_and_a_can_are_recovered(built: SceneSpecType) -> None:
    box, can = built.object("box"), built.object("can")
    assert box.shape.type == "box" and can.shape.type == "cylinder"
    assert _error_m(built, "box") < POSITION_TOLERANCE_M and _error_m(built, "can") < POSITION_TOLERANCE_M
    # the box's yaw modulo its half-turn symmetry, its edges whichever way round the fit names them
    yaw_error = (_yaw_deg(box.pose) - BOX_YAW_DEG + 90.0) % 180.0 - 90.0
    size = np.array(box.shape.size)
    if abs(yaw_error) > 45.0:
        yaw_error = (yaw_error + 90.0 + 45.0) % 90.0 - 45.0
        size = size[[1, 0, 2]]
    assert abs(yaw_error) < 2.0
    assert size == pytest.approx([0.08, 0.05, 0.04], abs=0.005)
    # the can shows its front half: the radius comes from the circle through the visible arc and top
    assert (can.shape.radius, can.shape.height) == (pytest.approx(0.035, abs=0.002), pytest.approx(0.1, abs=0.002))


def test_containers_are_detected_and_sized(built: SceneSpecType) -> None:
    pail, crate = built.object("pail"), built.object("crate")
    assert pail.shape.type == "bucket" and crate.shape.type == "basket"
    assert pail.shape.radius_top == pytest.approx(0.06, abs=0.005) and pail.shape.radius_bottom == pytest.approx(0.05, abs=0.005)
    assert pail.shape.height == pytest.approx(0.08, abs=0.003)
    t = crate.shape.wall_thickness
    outer = np.add(crate.shape.inner_size, (2 * t, 2 * t, t))
    assert outer == pytest.approx([0.13, 0.11, 0.055], abs=0.006)
    assert _error_m(built, "pail") < POSITION_TOLERANCE_M and _error_m(built, "crate") < POSITION_TOLERANCE_M


def test_a_cube_on_a_board_rests_on_the_board(built: SceneSpecType) -> None:
    lo, _ = object_aabb(built.object("cube"))
    assert lo[2] == pytest.approx(0.01, abs=0.003)
    assert built.object("board").shape.size[2] == pytest.approx(0.01, abs=0.002)


def test_the_scene_around_the_objects(built: SceneSpecType, picture) -> None:
    observation, _ = picture
    camera = built.cameras[0]
    assert camera.name == "observation" and (camera.width, camera.height) == (320, 240)
    assert np.allclose(camera.X_WC(), observation.X_WC, atol=1e-9)
    assert camera.intrinsics().K == pytest.approx(observation.intrinsics.K)
    assert np.allclose(np.subtract(camera.look_at, camera.position), observation.X_WC[:3, 2])
    table = built.table
    assert table.height == pytest.approx(0.0, abs=0.002)
    assert 0.6 <= min(table.size) and max(table.size) <= 2.0
    config = PrimitivesConfig()
    for obj in built.objects:
        lo, hi = object_aabb(obj)
        assert np.all(lo[:2] >= np.subtract(table.center, np.divide(table.size, 2))) and np.all(
            hi[:2] <= np.add(table.center, np.divide(table.size, 2)))
        assert config.mass_range_kg[0] <= obj.mass_kg <= config.mass_range_kg[1] and obj.friction == config.friction
    red, green, blue, _ = built.object("box").rgba
    assert red > 1.5 * max(green, blue)  # the mean colour of the box's pixels, shading and all
    assert built.object("box").mass_kg == pytest.approx(500.0 * 0.08 * 0.05 * 0.04, rel=0.15)
    check_scene(built)  # nothing interpenetrates, nothing below the table


def test_sensor_noise_keeps_the_shapes(built_noisy: SceneSpecType) -> None:
    kinds = {o.name: o.shape.type for o in built_noisy.objects}
    assert kinds == {"box": "box", "can": "cylinder", "pail": "bucket", "crate": "basket", "board": "box", "cube": "box"}
    for name in ("box", "can", "pail", "crate", "cube"):
        assert _error_m(built_noisy, name) < NOISY_POSITION_TOLERANCE_M, name
    assert abs((_yaw_deg(built_noisy.object("box").pose) - BOX_YAW_DEG + 45.0) % 90.0 - 45.0) < 3.0
    assert built_noisy.object("can").shape.radius == pytest.approx(0.035, abs=0.003)


def test_the_mesh_fallback_writes_a_hull(picture, tmp_path: Path) -> None:
    observation, masks = picture
    config = {"mesh_dir": str(tmp_path / "meshes"), "mesh_residual_m": 1e-9}
    scene = PRIMITIVES.create(config).build(observation, {"crate": masks["crate"]})
    crate = scene.object("crate")
    assert crate.shape.type == "mesh" and Path(crate.shape.path) == tmp_path / "meshes" / "crate.stl"
    lo, hi = object_aabb(crate)
    assert np.subtract(hi, lo) == pytest.approx([0.13, 0.11, 0.055], abs=0.01)
    check_scene(scene)
    assert PRIMITIVES.create(config).build(observation, {"crate": masks["crate"]}) == scene


def test_a_mask_without_depth_gives_a_thin_box_on_the_table(picture) -> None:
    observation, masks = picture
    depth = observation.depth.copy()
    depth[masks["cube"]] = 0.0
    blind = Observation(rgb=observation.rgb, depth=depth, intrinsics=observation.intrinsics, X_WC=observation.X_WC)
    cube = PrimitivesTwinBuilder().build(blind, {"cube": masks["cube"]}).object("cube")
    assert cube.shape.type == "box" and cube.pose[2] == pytest.approx(0.005, abs=0.002)
    assert np.hypot(cube.pose[0] - 0.5, cube.pose[1]) < 0.06  # where the mask's rays meet the table, behind the cube


def test_clear_errors(picture) -> None:
    observation, masks = picture
    with pytest.raises(BadInputError, match="no table left"):
        PrimitivesTwinBuilder().build(observation, {"everything": np.ones(observation.depth.shape, bool)})
    with pytest.raises(BadInputError, match="'crooked'"):
        PrimitivesTwinBuilder().build(observation, {"crooked": masks["box"].T})
    with pytest.raises(CasterError, match="mass_range_kg"):
        PRIMITIVES.validate_config({"mass_range_kg": (1.0, 0.5)})
