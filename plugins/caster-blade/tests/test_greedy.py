"""``greedy``: the contract suite, and what it does not check in the block world."""

from __future__ import annotations

from caster_blade.greedy import GreedyPlanner
from caster_blade.specs import GREEDY, GreedyConfig
from caster_core.testing import checks_for, parametrize_with_contracts
from caster_core.testing.fakes.planner import block_problem, fake_block_world
from caster_core.testing.fakes.planning import FakeSkeletonProposer
from caster_core.testing.fakes.transit import FakeTransitPlanner


@parametrize_with_contracts(GREEDY)
def test_greedy_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def _plan(goal: str):  # noqa: ANN202 - a Plan
    scene, library = fake_block_world()
    return GreedyPlanner(GreedyConfig(samples_per_skill=3)).plan(block_problem(goal), scene, library, FakeSkeletonProposer(),
                                                                  FakeTransitPlanner(), 0)


def test_effects_are_not_checked():
    assert "planner.predicted_collision_avoided" not in {c.name for c in checks_for(GREEDY)}
    plan = _plan("put(block, ?)")
    assert plan.found
    # the fake proposer offers pad_a first: greedy puts the block there although its predicted effect lands in the crate
    assert plan.steps[-1].call.key == "place[block,pad_a]"
    assert not any(n.status == "collision" for n in plan.tree)


def test_each_call_takes_its_first_feasible_sample():
    plan = _plan("put(block, ?)")
    for step, node_id in zip(plan.steps, plan.solution[1:]):
        node = plan.tree[node_id]
        assert node.sample == step.sample
        earlier = [n for n in plan.tree if n.parent == node.parent and n.call == node.call and n.sample < node.sample]
        assert all(n.status == "kinematics" for n in earlier)


def test_out_of_reach_fails_every_skeleton_with_its_reason():
    plan = _plan("put(block, pad_far)")
    assert not plan.found and plan.reason
    assert plan.skeletons and all(s["outcome"] == "failed" for s in plan.skeletons)
    assert any(n.status == "kinematics" for n in plan.tree)
