"""The ``paper`` suite: its twelve task files validate, their scenes fit the Panda's workspace,
load in the MuJoCo twin and are seen by their cameras; the CLI lists and shows them."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from caster_core.cli.main import main
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.scene import initial_poses
from caster_core.specs import BoxShape, CapsuleShape, CylinderShape, SphereShape
from caster_tasks.suite import PaperSuite

os.environ.setdefault("MUJOCO_GL", "egl")

TASKS = (
    "banana_in_pan", "block_in_basket", "close_lid", "cover_bucket", "draw_on_whiteboard", "pick_without_collision",
    "pile_blocks", "plate_orange", "pour_cup", "pour_kettle", "stack_bowl", "toast_bread",
)
SUITE = PaperSuite()
# What each reference grasps (close_lid pushes its lid, nothing is grasped).
GRASPED = {
    "banana_in_pan": ["banana"], "block_in_basket": ["block"], "cover_bucket": ["knob"], "draw_on_whiteboard": ["marker"],
    "pick_without_collision": ["block"], "pile_blocks": ["green_block", "red_block"], "plate_orange": ["orange"],
    "pour_cup": ["cup"], "pour_kettle": ["kettle"], "stack_bowl": [], "toast_bread": ["bread"], "close_lid": [],
}


def test_the_entry_point_names_the_suite_with_its_twelve_tasks() -> None:
    registry = Registry.discover()
    assert "paper" in registry.names(Kind.TASK_SUITE)
    assert "reference" in registry.get(Kind.TASK_SUITE, "paper").capabilities
    assert registry.create(Kind.TASK_SUITE, "paper").names() == TASKS


@pytest.mark.parametrize("name", TASKS)
def test_task_roles_reach_cameras_and_constraints(name: str) -> None:
    task = SUITE.load(name)
    assert task.name == name and task.prompt
    assert task.success is not None
    assert task.horizon_s <= task.clock.duration_s
    cameras = {c.name: c for c in task.scene.cameras}
    assert {"front", "top"} <= set(cameras)
    assert (cameras["front"].width, cameras["front"].height) == (640, 480)
    # Every object starts where the Panda reaches comfortably.
    for obj_name, X_WO in initial_poses(task.scene).items():
        x, y = X_WO[:2, 3]
        assert 0.35 <= x <= 0.7 and abs(y) < 0.25, f"{obj_name} at ({x:.2f}, {y:.2f})"
    # What the reference grasps fits between the open fingers (8 cm) with room to spare;
    # stack_bowl pinches the small bowl's 4 mm rim.
    for grasped in GRASPED[name]:
        shape = task.scene.object(grasped).shape
        if isinstance(shape, BoxShape):
            assert shape.size[1] < 0.07
        elif isinstance(shape, SphereShape | CylinderShape | CapsuleShape):
            assert 2 * shape.radius < 0.07
        else:
            assert 2 * max(getattr(shape, "radius_top", 0.0), getattr(shape, "radius_bottom", 0.0)) < 0.07
    assert task.constraints.max_force_n > 0
    assert set(task.irrelevant).isdisjoint(task.targets)


@pytest.fixture(scope="module")
def simulator():

    sim = Registry.discover().create("simulator", "mujoco", {"num_threads": 1})
    yield sim
    sim.close()


@pytest.mark.parametrize("name", TASKS)
def test_scene_loads_in_mujoco_and_the_front_camera_sees_every_object(simulator, name: str) -> None:
    task = SUITE.load(name)
    simulator.load(task.scene)
    assert set(simulator.object_names) == set(task.scene.object_names())
    observation = simulator.render("front")
    assert observation.rgb.shape == (480, 640, 3)
    assert observation.rgb.std() > 10.0
    seen = np.bincount(observation.segmentation.ravel() + 1, minlength=len(task.scene.objects) + 2)
    for i, obj in enumerate(task.scene.objects):
        if obj.name in (*task.targets, *task.context, *task.irrelevant) and not obj.name.startswith("water_"):
            assert seen[i + 2] > 30, f"{obj.name} covers only {seen[i + 2]} pixels of the front camera"


def test_cli_lists_every_task_as_json(capsys) -> None:
    assert main(["tasks", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {row["name"]: row for row in rows}
    assert set(TASKS) <= set(by_name)
    assert by_name["banana_in_pan"] == {"name": "banana_in_pan", "suite": "paper", "prompt": "put the banana in the pan",
                                        "objects": ["banana", "pan", "mug"]}
    assert "water_7" in by_name["pour_cup"]["objects"] and "water_8" not in by_name["pour_cup"]["objects"]


def test_cli_shows_a_task_with_its_roles_and_success(capsys) -> None:
    import yaml

    assert main(["tasks", "show", "close_lid"]) == 0
    out = capsys.readouterr().out
    task_text, summary_text = out.split("# summary")
    assert yaml.safe_load(task_text)["name"] == "close_lid"
    summary = yaml.safe_load(summary_text)
    assert summary["roles"] == {"targets": ["lid"], "context": ["chest"], "irrelevant": ["cup"]}
    assert summary["success"]["type"] == "all"
    assert summary["success"]["of"][0]["type"] == "hinge_angle"


def test_cli_names_the_closest_task_for_a_typo(capsys) -> None:
    assert main(["tasks", "show", "banana_in_pen"]) == 2
    err = capsys.readouterr().err
    assert "no task named 'banana_in_pen'" in err and "did you mean 'banana_in_pan'" in err
