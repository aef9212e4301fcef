"""The scene format: YAML loading with paths relative to the file, the physical checks and
their errors (through the CLI too), hinges, textures, cameras in both forms, and the example
in docs/scenes.md."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from caster_core.cli.main import main
from caster_core.errors import MissingFileError, SpecError
from caster_core.geometry import matrix_to_pose, transform_points
from caster_core.scene import CameraSpec, SceneSpec, check_scene, initial_poses
from caster_core.tasks import load_scene_file, load_task_file
from caster_core.testing.fixtures import tiny_scene

ROOT = Path(__file__).resolve().parents[1]
FAKES = {"CASTER_PLUGINS": "caster_core.testing.fakes:fake_specs"}

SCENE = {
    "table": {"size": [1.2, 0.8], "center": [0.5, 0.0], "height": 0.0},
    "objects": [
        {"name": "pan", "shape": {"type": "pan", "radius": 0.12, "wall_height": 0.05, "handle_length": 0.15},
         "pose": [0.5, 0.1, 0.025, 1, 0, 0, 0], "mass_kg": 0.8},
        {"name": "block", "shape": {"type": "box", "size": [0.04, 0.04, 0.04]},
         "pose": [0.5, 0.1, 0.024 + 0.001, 1, 0, 0, 0]},  # in the pan, on its 4 mm bottom (+1 mm)
        {"name": "bowl", "shape": {"type": "mesh", "path": "meshes/bowl.stl", "convex_decomposition": True,
                                   "resolution": 24, "max_parts": 24},
         "pose": [0.3, -0.2, 0.03, 1, 0, 0, 0]},
        {"name": "pot", "shape": {"type": "bucket", "radius_top": 0.09, "radius_bottom": 0.09, "height": 0.12},
         "pose": [0.7, -0.2, 0.06, 1, 0, 0, 0], "fixed": True},
        {"name": "lid", "shape": {"type": "cylinder", "radius": 0.095, "height": 0.01},
         "pose": [0.7, -0.2, 0.125, 1, 0, 0, 0],
         "attached": {"parent": "pot", "axis": [0, 1, 0], "anchor": [0.095, 0, 0.06], "range_rad": [0, 2.0]}},
    ],
    "cameras": [{"name": "front", "position": [1.2, 0, 0.6], "look_at": [0.5, 0, 0]}],
}


def write_bowl(path: Path) -> None:
    profile = np.array([[0, -0.03], [0.04, -0.03], [0.07, 0.0], [0.08, 0.03], [0.075, 0.03],
                        [0.065, 0.0], [0.035, -0.025], [0, -0.025]])
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.revolve(profile, sections=48).export(path)


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the bowl's mesh, shared by the module's tests so that the mesh is decomposed
    once (the decomposition is cached by file); each test writes the files it loads."""
    folder = tmp_path_factory.mktemp("scene") / "scenes"
    write_bowl(folder / "meshes" / "bowl.stl")
    return folder


def write_scene(folder: Path, data: dict, name: str = "scene.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data))
    return path


def changed(**objects: dict) -> dict:
    """SCENE with the named objects' fields updated."""
    data = copy.deepcopy(SCENE)
    for item in data["objects"]:
        item.update(objects.get(item["name"], {}))
    return data


def failure(folder: Path, data: dict) -> SpecError | MissingFileError:
    with pytest.raises((SpecError, MissingFileError)) as caught:
        load_scene_file(write_scene(folder, data))
    assert caught.value.exit_code == 2
    return caught.value


# --- loading --------------------------------------------------------------------------------------


def test_a_good_scene_loads_with_paths_made_absolute(scene_dir, monkeypatch):
    monkeypatch.chdir(scene_dir.parent.parent)  # the path is relative to the file, not the cwd
    scene = load_scene_file(write_scene(scene_dir, SCENE))
    bowl = scene.object("bowl")
    assert bowl.shape.path == (scene_dir / "meshes" / "bowl.stl").resolve()
    assert SceneSpec.model_validate(scene.model_dump()) == scene


def test_tiny_scene_passes_the_checks():
    check_scene(tiny_scene())


def test_a_task_file_finds_its_scene_file_and_an_inline_scene_resolves_against_the_task(scene_dir):
    task = {"name": "t", "prompt": "put the block in the bowl", "targets": ["block"], "context": ["bowl"]}
    write_scene(scene_dir, SCENE)
    by_path = load_task_file(write_scene(scene_dir, task | {"scene": "scene.yaml"}, "task.yaml"))
    inline = load_task_file(write_scene(scene_dir, task | {"scene": SCENE}, "inline.yaml"))
    assert by_path.scene == inline.scene
    assert inline.scene.object("bowl").shape.path.is_absolute()


# --- the errors of Done-when, and the other checks --------------------------------------------------


def test_negative_mass_names_the_object_and_the_field(scene_dir):
    error = failure(scene_dir, changed(bowl={"mass_kg": -0.5}))
    assert "objects[2].mass_kg" in error.message and "'bowl'" in error.message
    error = failure(scene_dir, changed(pan={"friction": -1.0}))
    assert "objects[0].friction" in error.message and "'pan'" in error.message


def test_a_missing_mesh_names_the_object_and_the_field(scene_dir):
    data = changed(bowl={"shape": {"type": "mesh", "path": "meshes/gone.stl"}})
    error = failure(scene_dir, data)
    assert isinstance(error, MissingFileError)
    assert "objects[2].shape.path" in error.message and "'bowl'" in error.message and "gone.stl" in error.message


def test_objects_inside_each_other_name_both(scene_dir):
    error = failure(scene_dir, changed(block={"pose": [0.5, 0.1 - 0.12, 0.025, 1, 0, 0, 0]}))  # through the pan wall
    assert "'pan'" in error.message and "'block'" in error.message and "objects[1].pose" in error.message
    error = failure(scene_dir, changed(block={"pose": [0.3 + 0.075, -0.2, 0.04, 1, 0, 0, 0]}))  # through the bowl wall
    assert "'bowl'" in error.message and "'block'" in error.message


def test_touching_resting_and_inside_a_hollow_pass(scene_dir):
    cases = [
        {"block": {"pose": [0.5, 0.1 - 0.12 - 0.02, 0.02, 1, 0, 0, 0]}},  # touching the pan's wall from outside
        {"block": {"shape": {"type": "sphere", "radius": 0.02}, "pose": [0.3, -0.2, 0.035, 1, 0, 0, 0]}},  # in the bowl
        {"block": {"pose": [0.7, -0.2, 0.13 + 0.02, 1, 0, 0, 0]}},  # on the lid
        {"lid": {"attached": SCENE["objects"][4]["attached"] | {"initial_rad": 1.2}}},  # lid opened
    ]
    for case in cases:
        load_scene_file(write_scene(scene_dir, changed(**case)))


def test_below_the_table_names_the_object(scene_dir):
    error = failure(scene_dir, changed(block={"pose": [0.9, 0.3, 0.01, 1, 0, 0, 0]}))
    assert "objects[1].pose" in error.message and "'block'" in error.message and "table" in error.message
    beside = changed(block={"pose": [1.5, 0.0, -0.5, 1, 0, 0, 0]})  # off the table's footprint
    load_scene_file(write_scene(scene_dir, beside))


def test_the_checks_use_the_hinges_initial_angle(scene_dir):
    # Opened by 3.1 rad about the rim, the lid hangs outside the pot around (0.89, -0.2, 0.115).
    block = {"pose": [0.89, -0.2, 0.115, 1, 0, 0, 0]}
    load_scene_file(write_scene(scene_dir, changed(block=block)))  # the closed lid is elsewhere
    opened = SCENE["objects"][4]["attached"] | {"range_rad": [0.0, 3.1], "initial_rad": 3.1}
    error = failure(scene_dir, changed(block=block, lid={"attached": opened}))
    assert "'lid'" in error.message and "'block'" in error.message


def test_hinge_errors_name_the_field(scene_dir):
    hinge = SCENE["objects"][4]["attached"]
    for change, fragment in [
        ({"parent": "pott"}, "objects[4].attached.parent"),
        ({"parent": "lid"}, "objects[4].attached.parent"),
        ({"initial_rad": 2.5}, "objects[4].attached.initial_rad"),
        ({"range_rad": [1.0, 0.5]}, "objects[4].attached.range_rad"),
        ({"axis": [0, 0, 0]}, "objects[4].attached.axis"),
    ]:
        error = failure(scene_dir, changed(lid={"attached": hinge | change}))
        assert fragment in error.message and "'lid'" in error.message, error.message
    error = failure(scene_dir, changed(lid={"fixed": True}))
    assert "objects[4].fixed" in error.message
    looped = changed(pot={"fixed": False, "attached": hinge | {"parent": "lid"}})
    assert "loop" in failure(scene_dir, looped).message


def test_shape_errors_leave_out_the_union_tag(scene_dir):
    error = failure(scene_dir, changed(pan={"shape": {"type": "pan", "radius": 0.05, "wall_height": 0.05, "wall_thickness": 0.06}}))
    assert "objects[0].shape.wall_thickness (object 'pan')" in error.message
    error = failure(scene_dir, changed(pan={"shape": {"type": "pan", "radius": 0.1, "wall_hieght": 0.05}}))
    assert "objects[0].shape" in error.message and "'pan'" in error.message


def test_textures_procedural_and_from_a_file(scene_dir):
    (scene_dir / "wood.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    scene = load_scene_file(write_scene(scene_dir, changed(
        pan={"texture": {"type": "checker", "colors": [[1, 1, 1, 1], [0, 0, 0, 1]], "period_m": 0.01}},
        block={"texture": {"type": "image", "path": "wood.png"}},
    )))
    assert scene.object("pan").texture.type == "checker"
    assert scene.object("block").texture.path == (scene_dir / "wood.png").resolve()
    error = failure(scene_dir, changed(block={"texture": {"type": "image", "path": "oak.png"}}))
    assert "objects[1].texture.path" in error.message
    error = failure(scene_dir, changed(block={"texture": {"type": "checker", "colors": [[2, 0, 0, 1], [0, 0, 0, 1]]}}))
    assert "objects[1].texture.colors" in error.message


# --- hinges -----------------------------------------------------------------------------------------


def test_a_hinged_lid_turns_about_its_anchor():
    data = changed(lid={"attached": SCENE["objects"][4]["attached"] | {"initial_rad": 0.5 * math.pi}})
    data["objects"][2]["shape"] = {"type": "sphere", "radius": 0.03}  # no mesh needed here
    scene = SceneSpec.model_validate(data)
    poses = initial_poses(scene)
    closed = initial_poses(scene, {"lid": 0.0})["lid"]
    np.testing.assert_allclose(closed[:3, 3], [0.7, -0.2, 0.125], atol=1e-12)
    # The anchor is the rim point (0.795, -0.2, 0.12) in W; a quarter turn about +y moves the
    # lid's centre (0.7, -0.2, 0.125) to (0.795 + 0.005, -0.2, 0.12 + 0.095).
    np.testing.assert_allclose(poses["lid"][:3, 3], [0.8, -0.2, 0.215], atol=1e-9)
    np.testing.assert_allclose(poses["lid"][:3, 2], [1.0, 0.0, 0.0], atol=1e-9)  # the lid's z now points along +x
    np.testing.assert_allclose(poses["pot"][:3, 3], [0.7, -0.2, 0.06])  # the parent does not move


# --- cameras --------------------------------------------------------------------------------------


def test_camera_forms_agree():
    look = CameraSpec(name="a", width=640, height=480, fovy_deg=50.0, position=(1.2, 0.3, 0.6), look_at=(0.5, 0.0, 0.05))
    X_WC = look.X_WC()
    np.testing.assert_allclose(X_WC[:3, :3].T @ X_WC[:3, :3], np.eye(3), atol=1e-12)
    assert abs(X_WC[2, 0]) < 1e-12  # image x is horizontal
    assert X_WC[2, 1] < 0  # image y points down in the world
    K = look.intrinsics()
    exact = CameraSpec(
        name="b", width=640, height=480, pose=tuple(matrix_to_pose(X_WC)),
        pinhole={"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy},
    )
    np.testing.assert_allclose(exact.X_WC(), X_WC, atol=1e-9)
    assert exact.intrinsics() == K
    assert exact.fovy_deg == pytest.approx(50.0)
    np.testing.assert_allclose(exact.position, look.position, atol=1e-9)
    # The look-at point projects to the principal point in both.
    for camera in (look, exact):
        p_C = transform_points(matrix_to_pose(np.linalg.inv(camera.X_WC())), np.array([look.look_at]))[0]
        k = camera.intrinsics()
        np.testing.assert_allclose([k.fx * p_C[0] / p_C[2] + k.cx, k.fy * p_C[1] / p_C[2] + k.cy], [320, 240], atol=1e-6)
    assert CameraSpec.model_validate(exact.model_dump()) == exact


def test_camera_form_errors():
    from pydantic import ValidationError

    pose = (0.5, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0)  # looking straight down
    with pytest.raises(ValidationError, match="pose disagrees"):
        CameraSpec(name="c", pose=pose, position=(0.0, 0.0, 1.0), look_at=(0.5, 0.0, 0.0))
    with pytest.raises(ValidationError, match="position and look_at, or pose"):
        CameraSpec(name="c", position=(0.0, 0.0, 1.0))
    with pytest.raises(ValidationError, match="pinhole disagrees"):
        CameraSpec(name="c", pose=pose, fovy_deg=60.0, pinhole={"fx": 500, "fy": 500, "cx": 320, "cy": 240})
    down = CameraSpec(name="c", position=(0.5, 0.0, 1.0), look_at=(0.5, 0.0, 0.0))
    np.testing.assert_allclose(down.X_WC()[:3, 2], [0, 0, -1])
    np.testing.assert_allclose(down.X_WC()[:3, 1], [-1, 0, 0])  # a vertical axis: image up is world +x


# --- through the CLI ------------------------------------------------------------------------------


def pipeline(folder: Path) -> Path:
    task = {"name": "scene-check", "prompt": "put the block in the bowl", "scene": "scene.yaml",
            "targets": ["block"], "context": ["bowl"]}
    write_scene(folder, task, "task.yaml")
    spec = {"name": "scene-demo", "task": "task.yaml", "num_videos": 1,
            "stages": {"simulator": {"plugin": "fake_simulator"}}}
    return write_scene(folder, spec, "pipeline.yaml")


@pytest.mark.parametrize("change, fragments", [
    ({}, ()),
    ({"bowl": {"mass_kg": -1.0}}, ("objects[2].mass_kg", "'bowl'")),
    ({"bowl": {"shape": {"type": "mesh", "path": "meshes/gone.stl"}}}, ("objects[2].shape.path", "'bowl'")),
    ({"block": {"pose": [0.5, -0.02, 0.025, 1, 0, 0, 0]}}, ("'pan'", "'block'", "inside each other")),
])
def test_pipeline_validate_reports_scene_errors_with_exit_code_2(scene_dir, change, fragments, capsys, monkeypatch):
    write_scene(scene_dir, changed(**change))
    monkeypatch.setenv("CASTER_PLUGINS", FAKES["CASTER_PLUGINS"])
    monkeypatch.delenv("CASTER_DEBUG", raising=False)
    capsys.readouterr()
    code = main(["pipeline", "validate", str(pipeline(scene_dir))])  # what the caster script runs and exits with
    printed = capsys.readouterr()
    if not fragments:
        assert code == 0, printed.err
        return
    assert code == 2, printed.out + printed.err
    assert "Traceback" not in printed.err and "hint:" in printed.err
    for fragment in fragments:
        assert fragment in printed.err, printed.err


# --- the documented example -------------------------------------------------------------------------


def test_the_example_in_docs_loads(tmp_path):
    text = (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8")
    example = re.search(r"<!-- example scene -->\s*```yaml\n(.*?)```", text, re.S)
    assert example, "docs/scenes.md lost its marked example scene"
    write_bowl(tmp_path / "meshes" / "bowl.stl")
    (tmp_path / "example.yaml").write_text(example.group(1))
    scene = load_scene_file(tmp_path / "example.yaml")
    kinds = {o.shape.type for o in scene.objects}
    assert {"pan", "mesh"} <= kinds and any(o.attached for o in scene.objects) and len(scene.cameras) == 2
    assert scene.table.size and scene.cameras[1].pose is not None
