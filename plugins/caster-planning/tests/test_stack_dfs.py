"""``stack_dfs``: the contract suite, backtracking over skeletons in the block world, shared
prefixes, and the search tree's picture."""

from __future__ import annotations

import json

import pytest

from caster_core.plots import search_tree_picture
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fakes.planner import block_problem, fake_block_world
from caster_core.testing.fakes.planning import FakeSkeletonProposer
from caster_core.testing.fakes.transit import FakeTransitPlanner
from caster_planning.enumerate import EnumerateProposer
from caster_planning.specs import STACK_DFS, StackDfsConfig
from caster_planning.stack_dfs import StackDfsPlanner


# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice (the fakes' runs in tests/testing keep the planner suite in it).
@pytest.mark.slow
@parametrize_with_contracts(STACK_DFS)
def test_stack_dfs_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def _plan(goal: str = "put(block, ?)", config: StackDfsConfig | None = None, proposer: object | None = None):  # noqa: ANN202
    scene, library = fake_block_world()
    return StackDfsPlanner(config or StackDfsConfig(samples_per_skill=3)).plan(
        block_problem(goal), scene, library, proposer or EnumerateProposer(), FakeTransitPlanner(), 0)


def test_a_skeleton_whose_place_collides_is_abandoned_for_the_next():
    plan = _plan()
    assert plan.found
    assert [s["outcome"] for s in plan.skeletons] == ["failed", "found"]
    assert plan.skeletons[0]["failed_prefix"] == "pick[block] -> place[block,pad_a]"
    assert "crate" in plan.skeletons[0]["why"]
    assert [s.call.key for s in plan.steps] == ["pick[block]", "place[block,pad_b]"]
    # every pick sample was tried under pad_a before the skeleton was given up: backtracking
    collided = [n for n in plan.tree if n.status == "collision"]
    assert len(collided) == 3 * 3 and {n.parent for n in collided} == {n.id for n in plan.tree if n.depth == 1 and n.call == "pick[block]"}


def test_skeletons_share_their_prefix_nodes():
    plan = _plan()
    picks = [n for n in plan.tree if n.call == "pick[block]"]
    assert len(picks) == 3  # the second skeleton reuses the first one's pick nodes
    assert plan.solution[1] in {n.id for n in picks}


def test_the_expansion_budget_ends_a_skeleton():
    plan = _plan(config=StackDfsConfig(samples_per_skill=3, max_expansions=2))
    assert plan.found  # pad_a's skeleton is cut after the root and one pick; pad_b's then succeeds
    assert plan.skeletons[0]["expansions"] == 2


def test_out_of_reach_gives_no_plan_with_a_reason():
    plan = _plan("put(block, pad_far)", proposer=FakeSkeletonProposer())
    assert not plan.found and "no skeleton left" in plan.reason
    assert any(n.status == "kinematics" for n in plan.tree)


def test_plan_json_and_tree_picture(tmp_path):
    plan = _plan()
    text = json.dumps(plan.to_json())
    assert '"found": true' in text and "place[block,pad_b]" in text
    picture = search_tree_picture(plan.tree, plan.solution, title="block world")
    assert picture.dtype.name == "uint8" and picture.ndim == 3 and picture.shape[1] >= 640


def test_an_entity_the_demonstrations_left_still_is_predicted_to_stay():
    from dataclasses import replace

    scene, library = fake_block_world()
    table = {key: {**entry, "moved": [0.0] * len(entry["entities"])} for key, entry in library.skills.items()}
    still = replace(library, skills=table)
    problem = block_problem("put(block, pad_b)")
    moved = StackDfsPlanner(StackDfsConfig(samples_per_skill=2)).plan(problem, scene, library, EnumerateProposer(), FakeTransitPlanner(), 0)
    kept = StackDfsPlanner(StackDfsConfig(samples_per_skill=2)).plan(problem, scene, still, EnumerateProposer(), FakeTransitPlanner(), 0)
    assert moved.found and "block" in moved.steps[-1].predicted  # the fake effect model lands the block on the pad
    assert kept.found and kept.steps[-1].predicted == {}  # nothing moves: every entity's share is 0
    off = StackDfsPlanner(StackDfsConfig(samples_per_skill=2, keep_unmoved=False)).plan(problem, scene, still, EnumerateProposer(),
                                                                                        FakeTransitPlanner(), 0)
    assert "block" in off.steps[-1].predicted
