"""Lowering scene objects to convex parts: primitives, hollow containers, meshes (hull and
decomposition), and the geometric queries the scene checks use."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from caster_core.errors import MissingFileError
from caster_core.geometry import pose_to_matrix, quat_from_rotvec
from caster_core.meshes import decompose_mesh, hull_vertices, load_mesh
from caster_core.scene import (
    BasketShape,
    BowlShape,
    BoxShape,
    BucketShape,
    CapsuleShape,
    CylinderShape,
    EllipsoidShape,
    MeshShape,
    ObjectSpec,
    PanShape,
    SphereShape,
    ToasterShape,
    TrayShape,
)
from caster_core.shapes import (
    GeomPart,
    mass_properties,
    object_aabb,
    object_parts,
    part_contains,
    parts_contain,
    penetration_depth,
    place_parts,
    shape_parts,
)


def obj(shape, pose=(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), name="thing") -> ObjectSpec:
    return ObjectSpec(name=name, shape=shape, pose=pose)


def bounds(parts) -> tuple[np.ndarray, np.ndarray]:
    from caster_core.shapes import part_aabb

    boxes = [part_aabb(p) for p in parts]
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


def bowl_mesh() -> trimesh.Trimesh:
    """A closed bowl (16 cm across, 6 cm tall, 5 mm wall) revolved from its profile (r, z)."""
    profile = np.array([[0, -0.03], [0.04, -0.03], [0.07, 0.0], [0.08, 0.03], [0.075, 0.03],
                        [0.065, 0.0], [0.035, -0.025], [0, -0.025]])
    return trimesh.creation.revolve(profile, sections=48)


# --- primitives -----------------------------------------------------------------------------------


def test_primitives_are_one_centred_part_with_the_scene_sizes():
    cases = [
        (BoxShape(type="box", size=(0.1, 0.2, 0.3)), "box", (0.1, 0.2, 0.3)),
        (CylinderShape(type="cylinder", radius=0.05, height=0.1), "cylinder", (0.05, 0.1)),
        (CapsuleShape(type="capsule", radius=0.02, length=0.1), "capsule", (0.02, 0.1)),
        (SphereShape(type="sphere", radius=0.03), "sphere", (0.03,)),
        (EllipsoidShape(type="ellipsoid", radii=(0.1, 0.05, 0.02)), "ellipsoid", (0.1, 0.05, 0.02)),
    ]
    for shape, kind, size in cases:
        (part,) = object_parts(obj(shape))
        assert (part.kind, part.size, part.X_OP) == (kind, size, (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("shape, inside, outside", [
    (BoxShape(type="box", size=(0.1, 0.2, 0.3)), [0.049, 0.099, 0.149], [0.051, 0.0, 0.0]),
    (CylinderShape(type="cylinder", radius=0.05, height=0.1), [0.035, 0.035, 0.049], [0.036, 0.036, 0.0]),
    (CapsuleShape(type="capsule", radius=0.02, length=0.1), [0.0, 0.0, 0.069], [0.0, 0.0, 0.071]),
    (SphereShape(type="sphere", radius=0.03), [0.0, 0.0299, 0.0], [0.022, 0.022, 0.0]),
    (EllipsoidShape(type="ellipsoid", radii=(0.1, 0.05, 0.02)), [0.099, 0.0, 0.0], [0.0, 0.0, 0.021]),
])
def test_part_contains_matches_each_primitive(shape, inside, outside):
    (part,) = shape_parts(shape)
    assert part_contains(part, np.array([inside, outside])).tolist() == [True, False]


def test_part_contains_uses_the_part_pose():
    q = quat_from_rotvec([0.0, 0.0, 0.5 * math.pi])
    part = GeomPart("box", (0.2, 0.02, 0.02), (1.0, 0.0, 0.0, *q))  # long along O's y after the turn
    assert part_contains(part, np.array([[1.0, 0.09, 0.0], [1.09, 0.0, 0.0]])).tolist() == [True, False]


def test_mass_properties_and_bounds_of_a_turned_box():
    shape = BoxShape(type="box", size=(0.2, 0.1, 0.05))
    volume, centre = mass_properties(shape_parts(shape))
    assert volume == pytest.approx(0.2 * 0.1 * 0.05)
    np.testing.assert_allclose(centre, 0.0, atol=1e-12)
    q = quat_from_rotvec([0.0, 0.0, 0.5 * math.pi])
    lo, hi = object_aabb(obj(shape, pose=(0.5, 0.0, 0.025, *q)))
    np.testing.assert_allclose(lo, [0.45, -0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.55, 0.1, 0.05], atol=1e-9)


# --- containers -----------------------------------------------------------------------------------

# (shape, outer extents of the body's bounding box, cavity points, wall points), in O.
CONTAINERS = {
    "pan": (
        PanShape(type="pan", radius=0.12, wall_height=0.05, wall_thickness=0.005, bottom_thickness=0.004),
        (0.24, 0.24, 0.05),
        [[0, 0, 0], [0.1, 0, 0.02], [0, -0.11, -0.015], [0.07, 0.07, -0.02]],
        [[0.1175, 0, 0], [0, -0.1175, 0.02], [0, 0, -0.023], [0.06, 0.06, -0.024]],
    ),
    "bowl": (
        BowlShape(type="bowl", radius=0.08, height=0.05, thickness=0.004, bottom_radius=0.04),
        (0.16, 0.16, 0.05),
        [[0, 0, 0], [0, 0, -0.02], [0.06, 0, 0.015], [0.04, 0.04, 0.01]],
        [[0, 0, -0.0235], [0.078, 0, 0.024], [0, -0.078, 0.024]],
    ),
    "basket": (
        BasketShape(type="basket", inner_size=(0.2, 0.15, 0.1), wall_thickness=0.01),
        (0.22, 0.17, 0.11),
        [[0, 0, 0], [0.095, 0.07, 0.05], [-0.095, -0.07, -0.04]],
        [[0.105, 0, 0], [0, -0.08, 0.05], [0, 0, -0.05]],
    ),
    "tray": (
        TrayShape(type="tray", size=(0.3, 0.2), height=0.03, thickness=0.005),
        (0.3, 0.2, 0.03),
        [[0, 0, 0], [0.14, 0.09, 0.01]],
        [[0.148, 0, 0], [0, 0, -0.013]],
    ),
    "bucket": (
        BucketShape(type="bucket", radius_top=0.12, radius_bottom=0.09, height=0.2, thickness=0.005),
        (0.24, 0.24, 0.2),
        [[0, 0, 0], [0.1, 0, 0.09], [0, 0.08, -0.09]],
        [[0.1175, 0, 0.099], [0, -0.0875, -0.099], [0, 0, -0.098]],
    ),
    "toaster": (
        ToasterShape(type="toaster", size=(0.28, 0.18, 0.2), slot_size=(0.14, 0.03, 0.12), slots=2, slot_gap=0.02),
        (0.28, 0.18, 0.2),
        [[0, 0.025, 0.05], [0.065, -0.025, -0.015], [0, -0.025, 0.09]],
        [[0, 0, 0.05], [0.1, 0.025, 0.05], [0, 0.025, -0.05], [0, 0.08, 0.09]],
    ),
}


@pytest.mark.parametrize("name", sorted(CONTAINERS))
def test_containers_are_hollow_convex_parts_with_the_origin_at_the_body_centre(name):
    shape, extents, cavity, wall = CONTAINERS[name]
    parts = object_parts(obj(shape))
    assert len(parts) >= 5
    lo, hi = bounds(parts)
    np.testing.assert_allclose(hi - lo, extents, atol=1e-3)
    np.testing.assert_allclose(0.5 * (lo + hi), 0.0, atol=1e-3)
    assert not parts_contain(parts, np.array(cavity, float)).any(), "a cavity point is inside a part"
    assert parts_contain(parts, np.array(wall, float)).all(), "a wall point is outside every part"
    for part in parts:
        if part.kind == "mesh":
            assert len(hull_vertices(part.vertices)) == len(part.vertices)  # every vertex is on the hull


def test_pan_handle_sticks_out_along_x_level_with_the_rim():
    plain = PanShape(type="pan", radius=0.1, wall_height=0.04)
    parts = object_parts(obj(plain.model_copy(update={"handle_length": 0.15})))
    assert len(parts) == len(object_parts(obj(plain))) + 1
    lo, hi = bounds(parts)
    assert hi[0] == pytest.approx(0.25) and lo[0] == pytest.approx(-0.1, abs=1e-3)
    assert hi[2] == pytest.approx(0.02)
    assert parts_contain(parts, np.array([[0.2, 0.0, 0.015]])).all()


def test_round_walls_follow_the_requested_segments_and_the_chord_error():
    coarse = object_parts(obj(PanShape(type="pan", radius=0.1, wall_height=0.04, segments=8)))
    assert len(coarse) == 1 + 8
    fine = object_parts(obj(PanShape(type="pan", radius=0.1, wall_height=0.04)))
    segments = len(fine) - 1
    assert 16 <= segments <= 64 and 0.1 * (1 - math.cos(math.pi / segments)) <= 0.001


def test_basket_volume_is_its_walls():
    shape = CONTAINERS["basket"][0]
    volume, centre = mass_properties(object_parts(obj(shape)))
    assert volume == pytest.approx(0.22 * 0.17 * 0.11 - 0.2 * 0.15 * 0.1, rel=1e-9)
    assert centre[2] < 0  # the bottom makes it bottom-heavy


def test_container_shapes_reject_impossible_sizes():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="wall_thickness"):
        PanShape(type="pan", radius=0.05, wall_height=0.04, wall_thickness=0.06)
    with pytest.raises(ValidationError, match="slots"):
        ToasterShape(type="toaster", size=(0.2, 0.1, 0.2), slot_size=(0.1, 0.05, 0.1), slots=2)
    with pytest.raises(ValidationError, match="thickness"):
        BowlShape(type="bowl", radius=0.05, height=0.01, thickness=0.009)


# --- meshes ---------------------------------------------------------------------------------------


def test_a_mesh_without_decomposition_is_its_convex_hull(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box((0.1, 0.2, 0.3)).export(path)
    (part,) = object_parts(obj(MeshShape(type="mesh", path=path, scale=2.0)))
    assert part.kind == "mesh" and part.vertices.shape == (8, 3)
    np.testing.assert_allclose(np.abs(part.vertices), [[0.1, 0.2, 0.3]] * 8)
    assert not part.vertices.flags.writeable


def test_a_relative_mesh_path_resolves_against_base_dir(tmp_path):
    trimesh.creation.icosphere(2, radius=0.05).export(tmp_path / "ball.obj")
    (part,) = object_parts(obj(MeshShape(type="mesh", path="ball.obj")), base_dir=tmp_path)
    assert np.linalg.norm(part.vertices, axis=1).max() == pytest.approx(0.05, rel=1e-3)


def test_a_missing_mesh_names_the_object_and_the_field(tmp_path):
    with pytest.raises(MissingFileError) as caught:
        object_parts(obj(MeshShape(type="mesh", path=tmp_path / "nothing.stl"), name="pot"))
    assert "pot" in caught.value.message and "shape.path" in caught.value.message
    assert caught.value.exit_code == 2


def test_a_concave_mesh_decomposes_into_convex_parts_that_keep_the_cavity(tmp_path):
    mesh = bowl_mesh()
    path = tmp_path / "bowl.stl"
    mesh.export(path)
    shape = MeshShape(type="mesh", path=path, convex_decomposition=True, resolution=24, max_parts=24)
    parts = object_parts(obj(shape))
    assert 4 <= len(parts) <= 24 and all(p.kind == "mesh" for p in parts)
    assert not parts_contain(parts, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.02], [0.03, 0.0, 0.01]])).any()
    assert parts_contain(parts, np.array([[0.0, 0.0, -0.0275], [0.0775, 0.0, 0.028], [0.0, -0.0775, 0.028]])).all()
    hull = object_parts(obj(shape.model_copy(update={"convex_decomposition": False})))
    assert parts_contain(hull, np.array([[0.0, 0.0, 0.0]])).all()  # the hull alone fills the cavity
    again = decompose_mesh(load_mesh(path), 24, 24)  # not the cached result: computed anew
    assert len(again) == len(parts) and all(np.array_equal(a, p.vertices) for a, p in zip(again, parts))


def test_decomposition_covers_an_open_surface_too():
    sphere = trimesh.creation.icosphere(3, radius=0.1)
    lower = trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] < 0.0])  # open, zero-thickness
    assert not lower.is_watertight
    parts = [GeomPart("mesh", (), vertices=v) for v in decompose_mesh(lower, 20, 16)]
    assert parts_contain(parts, np.array([[0.0, 0.0, -0.0995], [0.0995 * math.sqrt(0.5), 0.0, -0.0995 * math.sqrt(0.5)]])).all()
    assert not parts_contain(parts, np.array([[0.0, 0.0, -0.03], [0.0, 0.0, 0.02]])).any()


# --- distance queries -----------------------------------------------------------------------------


def test_penetration_depth_is_zero_for_contact_and_the_overlap_otherwise():
    cube = shape_parts(BoxShape(type="box", size=(0.1, 0.1, 0.1)))
    ball = shape_parts(SphereShape(type="sphere", radius=0.05))
    at = lambda x, y=0.0, z=0.0: pose_to_matrix(np.array([x, y, z, 1.0, 0.0, 0.0, 0.0]))  # noqa: E731
    a = place_parts(cube, at(0.0))
    assert penetration_depth(a, place_parts(cube, at(0.1))) == pytest.approx(0.0, abs=1e-9)
    assert penetration_depth(a, place_parts(cube, at(0.3))) == 0.0
    assert penetration_depth(a, place_parts(ball, at(0.095))) == pytest.approx(0.005, abs=1e-4)
    assert penetration_depth(a, place_parts(ball, at(0.05, 0.05, 0.1))) == 0.0  # a corner near the ball, apart
