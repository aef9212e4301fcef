"""The mug_tree domain in the MuJoCo twin: the demonstrations hang their mug, the tall mug does
not fit a low peg, layouts are reproducible, the hung predicate judges what it sees."""

from __future__ import annotations

import json

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.predicates import evaluate, evaluate_rollout
from caster_tasks.domains.mug_tree import MugTreeDomain

pytest.importorskip("mujoco")


def _hang(twin, seed: int, goal: str):
    domain = MugTreeDomain()
    task = domain.task(seed, "sc", goal)
    q, g, segments = domain.script(task, goal)
    twin.load(task.scene)
    return task, twin.rollout(q[None], g[None], task.clock.fps), segments


@pytest.mark.parametrize("seed", [0, 2])
def test_the_demonstration_goal_hangs_the_mug(twin, seed):
    goal = MugTreeDomain().demonstration_goal(seed)
    task, rollout, segments = _hang(twin, seed, goal)
    report = evaluate_rollout(task.success, task, rollout)
    assert report.passed[0], report.explain(0)
    assert [s.key for s in segments] == [f"pick[{goal[5:].split(',')[0]}]", f"place[{goal[5:-1].replace(' ', '')}]"]
    assert segments[0].end == segments[1].start and segments[1].end == task.clock.num_frames


def test_the_tall_mug_does_not_fit_a_low_peg(twin):
    task, rollout, _ = _hang(twin, 3, "hang(mug_tall, peg_low_2)")
    report = evaluate_rollout(task.success, task, rollout)
    assert not report.passed[0]
    assert "above the table" in report.explain(0)


def test_hung_fails_for_a_mug_standing_on_the_table():
    task = MugTreeDomain().task(0, "sc", "hang(mug_short, peg_low_1)")
    names = tuple(o.name for o in task.scene.objects if not o.fixed)
    poses = np.array([[list(task.scene.object(n).pose) for n in names]] * 10)[None]  # (1, 10, M, 7)
    report = evaluate(task.success, task, names, poses, np.zeros((1, len(names))))
    assert not report.passed[0] and "misses the handle's opening" in report.explain(0)


def test_layouts_are_reproducible_and_goals_checked():
    domain = MugTreeDomain()
    assert domain.scene(5, "lh") == domain.scene(5, "lh")
    assert domain.scene(5, "sc") != domain.scene(6, "sc")
    assert len([o for o in domain.scene(1, "lh").objects if o.name.startswith("mug")]) == 4
    assert "obstacle" in domain.scene(1, "gc").object_names()
    assert sorted({domain.demonstration_goal(s) for s in range(20)}) == sorted(
        {"hang(mug_short, peg_low_1)", "hang(mug_short, peg_low_2)", "hang(mug_tall, peg_high_1)", "hang(mug_tall, peg_high_2)"})
    with pytest.raises(BadInputError, match="no peg 'peg_9'"):
        domain.task(0, "sc", "hang(mug_short, peg_9)")
    with pytest.raises(BadInputError, match="is not hang"):
        domain.task(0, "sc", "put the mug away")


def test_demos_record_writes_demonstrations_and_refuses_failures(tmp_path, capsys):
    from caster_core.cli.main import main
    from caster_core.demos import load_demo, load_truth

    assert main(["demos", "record", "mug_tree", "--seeds", "2", "--out", str(tmp_path), "--cameras", "front"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["written"] == [2]
    demo, truth = load_demo(tmp_path / "seed_0002"), load_truth(tmp_path / "seed_0002")
    assert demo.goal == "hang(mug_short, peg_low_1)" and demo.num_frames == 481
    assert [c.name for c in demo.cameras] == ["front"] and demo.cameras[0].rgb.shape == (121, 240, 320, 3)
    assert 0.05 < demo.gripper_width[truth.segments[1].start + 5] < 0.065  # the fingers rest on the 6 cm mug
    assert demo.gripper_width[0] == pytest.approx(0.08, abs=1e-3)
    assert main(["demos", "record", "mug_tree", "--seeds", "3", "--goal", "hang(mug_tall, peg_low_2)",
                 "--out", str(tmp_path), "--cameras", "front"]) == 1
    assert not (tmp_path / "seed_0003").exists()
    assert main(["demos", "record", "mug_tree", "--seeds", "2", "--out", str(tmp_path), "--cameras", "nowhere", "--overwrite"]) == 2
    assert "no camera ['nowhere']" in capsys.readouterr().err
