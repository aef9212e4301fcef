"""The policy folder's trial helpers: which learned skills a policy made of skills runs for a
goal (the proposer's first skeleton, look-alikes grounded on the learned keys), and a trial
without a skeleton."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caster_core.policy_training import first_skeleton, policy_trial

pytest.importorskip("caster_tasks")
pytest.importorskip("caster_planning")

SKILLS = ("pick[mug_short]", "place[mug_short,peg_low_1]", "pick[mug_tall]", "place[mug_tall,peg_high_2]")


@pytest.fixture(scope="module")
def registry():  # noqa: ANN201 - a Registry
    from caster_core.registry import Registry

    return Registry.discover()


def test_the_first_skeleton_in_learned_keys(registry) -> None:  # noqa: ANN001
    domain = registry.create("domain", "mug_tree")
    goal = domain.trial_goal(5000, "lh")
    task = domain.task(5000, "lh", goal)
    skeleton = first_skeleton(registry, SKILLS, task, goal)
    # four mugs, each picked then placed; the second short and tall mugs run the keys learned on the first
    assert skeleton == SKILLS + SKILLS
    assert first_skeleton(registry, SKILLS[:2], task, goal) is None  # nothing learned for the tall mugs


def test_a_trial_without_a_skeleton_fails_without_running(registry, tmp_path: Path) -> None:  # noqa: ANN001
    domain = registry.create("domain", "mug_tree")
    goal = domain.trial_goal(5000, "sc")
    result = policy_trial(domain.task(5000, "sc", goal), goal, twin=None, policy=None, seed=5000, out=tmp_path, skills=None)
    assert result["found"] is False and result["success"] is False and result["partial"] == 0.0
    assert json.loads((tmp_path / "result.json").read_text()) == result
