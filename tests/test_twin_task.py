"""caster_core.tasks.twin_task: a task moved into the scene a TwinBuilder built."""

from __future__ import annotations

import pytest

from caster_core.errors import BadInputError
from caster_core.specs import SceneSpec
from caster_core.tasks import twin_task
from caster_core.testing.fixtures import tiny_task


def built_scene(without: str = "") -> SceneSpec:
    task = tiny_task()
    moved = [o.model_copy(update={"pose": (o.pose[0] + 0.01, *o.pose[1:])}) for o in task.scene.objects if o.name != without]
    return SceneSpec(table=task.scene.table.model_copy(update={"height": 0.002}), objects=tuple(moved))


def test_the_twin_task_takes_the_built_objects_and_table_and_keeps_robot_cameras_and_roles() -> None:
    task = tiny_task()
    twin = twin_task(task, built_scene())
    assert twin.scene.table.height == 0.002
    assert twin.scene.object("block").pose[0] == pytest.approx(task.scene.object("block").pose[0] + 0.01)
    assert twin.scene.robot == task.scene.robot and twin.scene.cameras == task.scene.cameras
    assert (twin.targets, twin.success, twin.descriptions) == (task.targets, task.success, task.descriptions)


def test_an_object_the_picture_did_not_give_is_a_clear_error() -> None:
    with pytest.raises(BadInputError, match=r"no \['mug'\].*built: \['block', 'bowl'\]") as info:
        twin_task(tiny_task(), built_scene(without="mug"))
    assert "segmenter" in (info.value.hint or "")
