"""The cabinet domain in the MuJoCo twin: the demonstrations open the door and fetch their
things, with the door shut nothing inside can be reached, layouts are reproducible, bad goals
and variants are clear errors, and the domain passes its contract suite."""

from __future__ import annotations

import json

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.geometry import quat_to_matrix
from caster_core.kinematics import RobotKinematics
from caster_core.predicates import evaluate_rollout
from caster_core.scene import initial_poses
from caster_core.testing import parametrize_with_contracts
from caster_tasks.domains.cabinet import INNER_M, OUTER_M, WALL_M, CabinetDomain, Fetch, Goal, cabinet_frame, fetch_script
from caster_tasks.references import home_tcp, script_trajectory
from caster_tasks.specs import CABINET

pytest.importorskip("mujoco")


@parametrize_with_contracts(CABINET)
def test_cabinet_contract(contract) -> None:
    contract()


def _door_angle(rollout, scene, frame: int) -> float:
    """The door's turn about world z from its start (rad)."""
    k = rollout.object_names.index("door")
    R0, R = (quat_to_matrix(rollout.object_poses[0, f, k, 3:]) for f in (0, frame))
    turn = R @ R0.T
    return float(np.arctan2(turn[1, 0], turn[0, 0]))


@pytest.mark.parametrize(("variant", "seed"), [("sc", 0), ("sc", 1), ("gc", 0), ("gc", 1), ("lh", 2)])
def test_the_demonstration_goal_succeeds(twin, variant, seed):
    domain = CabinetDomain()
    goal = domain.demonstration_goal(seed, variant)
    task = domain.task(seed, variant, goal)
    q, g, segments = domain.script(task, goal)
    twin.load(task.scene)
    rollout = twin.rollout(q[None], g[None], task.clock.fps)
    report = evaluate_rollout(task.success, task, rollout)
    assert report.passed[0], report.explain(0)
    things = [f.thing for f in Goal.parse(goal).fetches]
    assert len(things) == (3 if variant == "lh" else 1)
    assert [s.key for s in segments] == ["open[door,cabinet]"] + [k for t in things for k in (f"pick[{t}]", f"place[{t},tray]")]
    assert segments[0].start == 0 and segments[-1].end == task.clock.num_frames
    assert all(a.end == b.start for a, b in zip(segments, segments[1:]))
    assert abs(_door_angle(rollout, task.scene, segments[0].end)) > 1.4  # the door was pulled open (OPEN_TO_RAD 1.66)


def test_with_the_door_shut_nothing_inside_can_be_reached(twin):
    """The cavity is closed on every side: walls, roof and floor, and the shut door over the
    opening; a script that skips the opening meets the door and the block stays where it is."""
    domain = CabinetDomain()
    task = domain.task(0, "sc", "fetch(block, tray)")
    scene = task.scene
    poses = initial_poses(scene)
    X_KW = np.linalg.inv(cabinet_frame(scene))
    depth, width, height = OUTER_M
    # The block in the cavity; the door covers the whole opening, right in front of it.
    block_K = X_KW @ poses["block"][:, 3]
    assert -0.5 * depth < block_K[0] < 0.5 * depth - WALL_M and abs(block_K[1]) < 0.5 * INNER_M[1]
    assert WALL_M < block_K[2] < WALL_M + INNER_M[0]
    corners = np.array([[sx, sy, sz, 1.0] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)]) * [
        *scene.object("door").shape.size, 1.0]
    door_K = (X_KW @ poses["door"] @ corners.T)[:3]
    assert door_K[1].min() <= -0.5 * INNER_M[1] and door_K[1].max() >= 0.5 * INNER_M[1]
    assert door_K[2].min() <= WALL_M and door_K[2].max() >= WALL_M + INNER_M[0]
    assert -0.5 * depth - 0.02 < door_K[0].min() < door_K[0].max() < -0.5 * depth
    # In the twin: the hand meets the door, which does not give; the block does not move.
    kinematics = RobotKinematics.load("panda")
    script, _ = fetch_script(task, Goal.parse("fetch(block, tray)"), home_tcp(task, kinematics)[:3].copy(), open_door=False)
    q, g = script_trajectory(task, script, kinematics)
    twin.load(scene)
    rollout = twin.rollout(q[None], g[None], task.clock.fps)
    report = evaluate_rollout(task.success, task, rollout)
    assert not report.passed[0] and "outside the rim" in report.explain(0)
    k = rollout.object_names.index("block")
    assert np.linalg.norm(rollout.object_poses[0, -1, k, :3] - rollout.object_poses[0, 0, k, :3]) < 0.005
    assert abs(_door_angle(rollout, scene, -1)) < 0.05
    assert rollout.peak_contact_force_n[0, rollout.object_names.index("door")] > 50.0


def test_layouts_are_reproducible_and_goals_checked():
    domain = CabinetDomain()
    assert domain.scene(5, "lh") == domain.scene(5, "lh") and domain.layout(5, "gc") == CabinetDomain().layout(5, "gc")
    assert domain.scene(5, "sc") != domain.scene(6, "sc")
    counts = {len(domain.layout(s, "lh").things) for s in range(20)}
    assert counts == {2, 3}
    assert "obstacle" in domain.scene(1, "gc").object_names() and "obstacle" not in domain.scene(1, "sc").object_names()
    assert {domain.demonstration_goal(s) for s in range(20)} == {"fetch(block, tray)"}
    assert domain.demonstration_goal(2, "lh") == "fetch(block, tray) & fetch(can, tray) & fetch(block_2, tray)"
    assert domain.demonstration_goal(2, "lh") in domain.goals(2, "lh")
    assert domain.demonstration_goal(0, "lh") == "fetch(block, tray) & fetch(can, tray)"
    assert Goal.parse(" fetch(can,tray)&fetch( block , tray ) ") == Goal((Fetch("can", "tray"), Fetch("block", "tray")))
    for goal, message in [("put the block away", "is not VERB"), ("fetch(block, tray) &", "'' is not VERB"),
                          ("hang(block, tray)", "is not fetch"), ("fetch(block, ?)", "is not fetch"),
                          ("fetch(can, tray)", "no thing 'can'"), ("fetch(block, cabinet)", "'cabinet' is not a target"),
                          ("fetch(block, tray) & fetch(block, tray)", "more than one atom")]:
        with pytest.raises(BadInputError, match=message):
            domain.task(0, "sc", goal)
    with pytest.raises(BadInputError, match="no variant 'hard'"):
        domain.scene(0, "hard")


def test_demos_record_shows_the_variants_own_demonstration_goal(tmp_path, capsys):
    """``caster demos record --variant lh`` demonstrates every thing of the layout in turn."""
    from caster_core.cli.main import main
    from caster_core.demos import load_demo, load_truth

    assert main(["demos", "record", "cabinet", "--variant", "lh", "--seeds", "0", "--out", str(tmp_path),
                 "--cameras", "side", "--stride", "24"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["written"] == [0] and summary["variant"] == "lh"
    demo, truth = load_demo(tmp_path / "seed_0000"), load_truth(tmp_path / "seed_0000")
    assert demo.goal == "fetch(block, tray) & fetch(can, tray)"
    assert [s.key for s in truth.segments] == ["open[door,cabinet]", "pick[block]", "place[block,tray]", "pick[can]", "place[can,tray]"]
    assert demo.cameras[0].rgb.shape[1:] == (240, 320, 3)
    # the contact segmenter finds the same skills on their entities: the handle's grasp opens the door
    from caster_core.plugin import Kind
    from caster_core.registry import Registry

    found = Registry.discover().create(Kind.TEMPORAL_SEGMENTER, "contact").segment(demo, demo.task.object_descriptions())
    assert [s.key for s in found] == [s.key for s in truth.segments]
    assert max(abs(a.end - b.end) for a, b in zip(found, truth.segments)) <= 1.5 * demo.fps
