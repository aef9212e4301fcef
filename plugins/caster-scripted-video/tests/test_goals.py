"""The ideal profile's goals are physically realizable: what an ideal video ends with, set in the
MuJoCo twin and left to settle, stays put and meets the task's predicate.

For each paper task and seed, the script's final poses become the scene's poses (a part on a
hinge at its final angle; particles, which the scene format packs into their vessel, are left
out and judged by the predicate on the script's own motion), the twin runs 1 s with the robot
at home, and every object must move less than :data:`SETTLE_M` and turn less than
:data:`SETTLE_RAD`; the predicate is judged on the script's motion with its last frame replaced
by the settled poses. The twin and the task suite come through the registry (public path)."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.geometry import matrix_to_pose, matrix_to_quat, pose_to_matrix, quat_angle, rotvec_from_quat
from caster_core.kinematics import RobotKinematics
from caster_core.predicates import evaluate
from caster_core.registry import Registry
from caster_core.scene import initial_poses
from caster_core.specs import TaskSpec
from caster_scripted_video.script import make_script
from caster_scripted_video.specs import ScriptedConfig

PAPER_TASKS = ("banana_in_pan", "block_in_basket", "close_lid", "cover_bucket", "draw_on_whiteboard", "pick_without_collision",
               "pile_blocks", "plate_orange", "pour_cup", "pour_kettle", "stack_bowl", "toast_bread")
SETTLE_M = 0.005
SETTLE_RAD = 0.05
SETTLE_S = 1.0


@pytest.fixture(scope="module")
def setup():
    from caster_core.tasks import resolve_task, task_names

    registry = Registry.discover()
    if not set(PAPER_TASKS) <= set(task_names(registry)) or "mujoco" not in registry.names("simulator"):
        pytest.skip("needs the paper task suite (plugins/caster-tasks) and the mujoco twin (plugins/caster-mujoco)")
    return registry, {name: resolve_task(name, registry) for name in PAPER_TASKS}


def final_scene(task: TaskSpec, names: tuple[str, ...], final: np.ndarray) -> TaskSpec:
    """``task`` with its objects at the poses ``final`` ``(M, 7)`` of ``names``, particles left out."""
    data = task.model_dump(mode="json")
    particles = task.scene.all_particle_names()
    data["scene"]["particles"] = []
    data["success"] = None
    data["scene"]["objects"] = [o for o in data["scene"]["objects"] if o["name"] not in particles]
    start = initial_poses(task.scene)
    by_name = dict(zip(names, final))
    for obj in data["scene"]["objects"]:
        name = obj["name"]
        if name not in by_name:
            continue
        hinge = task.scene.object(name).attached
        if hinge is None:
            obj["pose"] = [float(v) for v in by_name[name]]
            continue
        # The part keeps its pose at angle 0; its final angle is the turn about the hinge axis.
        X_PW = np.linalg.inv(start[hinge.parent])
        R_start = (X_PW @ start[name])[:3, :3]
        R_final = (X_PW @ pose_to_matrix(by_name[name]))[:3, :3]
        turn = rotvec_from_quat(matrix_to_quat(R_final @ R_start.T))
        obj["attached"]["initial_rad"] = float(np.clip(hinge.initial_rad + turn @ hinge.axis_unit(), *hinge.range_rad))
    return TaskSpec.model_validate(data)


def check_task(registry: Registry, task: TaskSpec, seeds: range) -> None:
    simulator = registry.create("simulator", "mujoco", {"sleep": True})
    kinematics = RobotKinematics.load(task.scene.robot.name)
    knobs = ScriptedConfig(profile="ideal").knobs()
    fps = task.clock.fps
    steps = int(SETTLE_S * fps) + 1
    for seed in seeds:
        script = make_script(task, seed, task.clock.num_frames, fps, knobs, task.scene.cameras[0].X_WC()[:3, 3])
        settled_task = final_scene(task, script.names, script.poses[-1])
        simulator.load(settled_task.scene)
        q = np.repeat(kinematics.home[None, None], steps, axis=1)
        rollout = simulator.rollout(q, np.zeros((1, steps)), fps)
        names = rollout.object_names
        start = np.stack([matrix_to_pose(initial_poses(settled_task.scene)[n]) for n in names])
        end = rollout.object_poses[0, -1]
        moved = np.linalg.norm(end[:, :3] - start[:, :3], axis=1)
        turned = quat_angle(end[:, 3:], start[:, 3:])
        worst = int(np.argmax(moved))
        assert moved.max() < SETTLE_M and turned.max() < SETTLE_RAD, (
            f"{task.name} seed {seed}: '{names[worst]}' moves {100 * moved[worst]:.1f} cm (turns "
            f"{np.degrees(turned.max()):.1f} deg) when left at the ideal video's final pose")
        poses = script.poses.copy()
        for i, name in enumerate(script.names):
            if name in names:
                poses[-1, i] = end[names.index(name)]
        report = evaluate(task.success, task, script.names, poses[None], np.zeros((1, len(script.names))))
        assert report.passed[0], f"{task.name} seed {seed}: {report.explain(0)}"


@pytest.mark.parametrize("name", PAPER_TASKS)
def test_ideal_goals_stay_put_and_succeed_in_the_twin(setup, name) -> None:
    registry, tasks = setup
    check_task(registry, tasks[name], range(3))


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER_TASKS)
def test_ideal_goals_stay_put_and_succeed_in_the_twin_for_20_seeds(setup, name) -> None:
    registry, tasks = setup
    check_task(registry, tasks[name], range(20))
