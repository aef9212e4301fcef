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
                 "--out", str(tmp_path), "--cameras", "front", "--stride", "16"]) == 1  # fewer frames to render: it fails either way
    assert not (tmp_path / "seed_0003").exists()
    assert main(["demos", "record", "mug_tree", "--seeds", "2", "--out", str(tmp_path), "--cameras", "nowhere", "--overwrite"]) == 2
    assert "no camera ['nowhere']" in capsys.readouterr().err


# --- goals of several mugs, trial goals, lh colours ---------------------------------------------


def test_a_single_hang_gives_the_task_it_always_gave():
    """Digests of the scene and task JSON as this module gave them before goals joined by &
    (the recorded demonstrations used them): sc and gc layouts and single-mug tasks unchanged."""
    import hashlib

    def digest(model) -> str:
        return hashlib.sha256(model.model_dump_json().encode()).hexdigest()[:16]

    domain = MugTreeDomain()
    assert digest(domain.scene(0, "sc")) == "918a9e8b9d74919f"
    assert digest(domain.scene(1, "gc")) == "298d53c0bdf26520"
    task = domain.task(2, "sc", "hang(mug_short, peg_low_1)")
    assert digest(task) == "963709f5b39e4663"
    assert task.clock.num_frames == 481 and task.horizon_s == 12.0
    assert task.targets == ("mug_short",) and task.context == ("peg_low_1",)


def test_goals_joined_by_and_with_open_pegs():
    domain = MugTreeDomain()
    goal = "hang(mug_tall, peg_high_2) & hang(mug_short, ?) & hang(mug_short_2, peg_low_1)"
    task = domain.task(3, "lh", goal)
    assert task.targets == ("mug_tall", "mug_short", "mug_short_2")
    assert task.context == ("peg_low_1", "peg_low_2", "peg_high_1", "peg_high_2")  # ? names every peg
    assert task.irrelevant == ("mug_tall_2",)
    assert task.clock.num_frames == 24 * (12 * 3 + 8) + 1 and task.horizon_s == 36.0
    parts = task.success.of
    assert [p.type for p in parts] == ["hung", "any", "hung", "max_force"]
    assert (parts[0].object, parts[0].peg) == ("mug_tall", "peg_high_2")
    assert [(h.type, h.object, h.peg) for h in parts[1].of] == [("hung", "mug_short", p) for p in
                                                                ("peg_low_1", "peg_low_2", "peg_high_1", "peg_high_2")]
    assert parts[3].objects == ("mug_tall_2",) and parts[3].limit_n == 20.0
    assert task.prompt == ("hang a tall blue mug on the high left gold peg of the mug tree, "
                           "then hang a short red mug on a gold peg of the mug tree, "
                           "then hang a short pink mug on the low right gold peg of the mug tree")
    two = domain.task(0, "sc", "hang(mug_short, ?) & hang(mug_tall, ?)")
    assert [p.type for p in two.success.of] == ["any", "any"]  # every mug named, no obstacle: no max_force
    assert two.irrelevant == () and two.clock.num_frames == 24 * 32 + 1
    gc = domain.task(0, "gc", "hang(mug_short, peg_low_1) & hang(mug_tall, peg_high_1)")
    assert gc.success.of[-1].objects == ("obstacle",) and gc.context == ("peg_low_1", "peg_high_1")
    with pytest.raises(BadInputError, match="no mug 'mug_tall_2'"):
        domain.task(0, "sc", "hang(mug_short, ?) & hang(mug_tall_2, ?)")
    with pytest.raises(BadInputError, match="more than one atom"):
        domain.task(0, "sc", "hang(mug_short, ?) & hang(mug_short, peg_low_1)")
    with pytest.raises(BadInputError, match="is not hang"):
        domain.task(0, "sc", "hang(mug_short, ?) & fetch(mug_tall, peg_low_1)")


def test_trial_goals_hang_every_mug_of_the_layout_anywhere():
    domain = MugTreeDomain()
    assert domain.trial_goal(7, "sc") == domain.trial_goal(8, "gc") == "hang(mug_short, ?) & hang(mug_tall, ?)"
    assert domain.trial_goal(7, "lh") == "hang(mug_short, ?) & hang(mug_tall, ?) & hang(mug_short_2, ?) & hang(mug_tall_2, ?)"
    task = domain.task(7, "lh", domain.trial_goal(7, "lh"))
    assert task.targets == ("mug_short", "mug_tall", "mug_short_2", "mug_tall_2") and task.horizon_s == 48.0
    with pytest.raises(BadInputError, match="nope"):
        domain.trial_goal(0, "nope")


def test_lh_look_alikes_have_their_own_colours():
    colours = pytest.importorskip("caster_vision.segmentation.colours")
    domain = MugTreeDomain()
    task = domain.task(4, "lh", "hang(mug_short, peg_low_1)")
    scene = task.scene
    for first, second, word in (("mug_short", "mug_short_2", "pink"), ("mug_tall", "mug_tall_2", "green")):
        a, b = scene.object(first), scene.object(second)
        assert a.shape == b.shape and a.mass_kg == b.mass_kg and a.rgba != b.rgba
        assert word in task.descriptions[second] and word in colours.COLOUR_WORDS
        assert task.descriptions[second] == f"a {first.split('_')[1]} {word} mug"
    assert task.descriptions["mug_short"] == "a short red mug" and task.descriptions["mug_tall"] == "a tall blue mug"
    # The colour segmenter's prototypes: each mug nearest the word of its own description.
    names = ["mug_short", "mug_tall", "mug_short_2", "mug_tall_2"]
    rgb = np.array([[255 * c for c in scene.object(n).rgba[:3]] for n in names])
    words = [colours.parse(task.descriptions[n]).colours_rgb[0] for n in names]
    distance = colours.colour_distance(rgb, np.array(words), 0.5, (0.5, 1.5))
    assert list(distance.argmin(axis=1)) == [0, 1, 2, 3]


def test_the_script_hangs_several_mugs_in_the_written_order(twin):
    domain = MugTreeDomain()
    goal = "hang(mug_short, peg_low_1) & hang(mug_tall, peg_high_1)"
    task = domain.task(5000, "sc", goal)
    q, g, segments = domain.script(task, goal)
    assert [s.key for s in segments] == ["pick[mug_short]", "place[mug_short,peg_low_1]", "pick[mug_tall]",
                                         "place[mug_tall,peg_high_1]"]
    assert segments[0].start == 0 and segments[-1].end == task.clock.num_frames == q.shape[0]
    assert all(a.end == b.start for a, b in zip(segments, segments[1:]))
    assert g[segments[1].end] < 0.01 and g[segments[2].end] > 0.99  # place: until let go; pick: until closed
    twin.load(task.scene)
    report = evaluate_rollout(task.success, task, twin.rollout(q[None], g[None], task.clock.fps))
    assert report.passed[0], report.explain(0)
    with pytest.raises(BadInputError, match="named pegs"):
        domain.script(domain.task(5000, "sc", "hang(mug_short, ?)"), "hang(mug_short, ?)")
