"""``pddl``: the contract suite, the mug tree's and the cabinet's symbolic plans, pruning."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pyperplan.search import breadth_first_search

from caster_blade.pddl import PddlProposer, problem_pddl
from caster_blade.specs import PDDL
from caster_core.errors import BadInputError
from caster_core.geometry import pose_to_matrix
from caster_core.planning import PlanningProblem, SkillCall, format_skeleton
from caster_core.scene import initial_poses
from caster_core.testing import parametrize_with_contracts
from caster_tasks.domains.cabinet import CabinetDomain
from caster_tasks.domains.mug_tree import MugTreeDomain

MUG_SKILLS = ("pick[mug_short]", "pick[mug_tall]", "place[mug_short,peg_low_1]", "place[mug_short,peg_low_2]",
              "place[mug_tall,peg_high_1]", "place[mug_tall,peg_high_2]")


@parametrize_with_contracts(PDDL)
def test_pddl_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def _mug_problem(variant: str = "lh", seed: int = 5000) -> PlanningProblem:
    domain = MugTreeDomain()
    goal = domain.trial_goal(seed, variant)
    task = domain.task(seed, variant, goal)
    keys = MUG_SKILLS + (("pick[mug_short_2]", "pick[mug_tall_2]", "place[mug_short_2,peg_low_1]", "place[mug_short_2,peg_low_2]",
                          "place[mug_tall_2,peg_high_1]", "place[mug_tall_2,peg_high_2]") if variant == "lh" else ())
    return PlanningProblem.of(goal, keys, task.object_descriptions(), domain.symbols(task, initial_poses(task.scene)))


def test_four_mugs_go_only_where_a_learned_skill_puts_them():
    skeletons = PddlProposer().propose(_mug_problem(), (), 8)
    assert len(skeletons) == 8
    for skeleton in skeletons:
        assert len(skeleton) == 8  # a pick and a place per mug, nothing else
        pegs = [c.anchor for c in skeleton if c.name == "place"]
        assert sorted(pegs) == ["peg_high_1", "peg_high_2", "peg_low_1", "peg_low_2"]
        for call in skeleton:
            if call.name == "place":
                assert ("short" in call.entities[0]) == ("low" in call.anchor)


def test_the_first_skeleton_is_pyperplans_plan():
    proposer = PddlProposer()
    problem = _mug_problem()
    first = proposer.propose(problem, (), 1)[0]
    plan = breadth_first_search(proposer._task(problem, problem.symbols))
    assert [c.key for c in first] == [op.name.strip("()").replace(" ", "[", 1).replace(" ", ",") + "]" for op in plan]


def test_failed_prefixes_are_never_proposed_again():
    proposer = PddlProposer()
    problem = _mug_problem()
    first = proposer.propose(problem, (), 1)[0]
    failed = (first[:2], (SkillCall.parse("pick[mug_tall]"),))
    again = proposer.propose(problem, failed, 6)
    assert again
    assert all(s[:2] != first[:2] and s[0].key != "pick[mug_tall]" for s in again)


def test_the_cabinet_is_opened_first():
    domain = CabinetDomain()
    goal = domain.demonstration_goal(5000, "sc")
    task = domain.task(5000, "sc", goal)
    poses = initial_poses(task.scene)
    problem = PlanningProblem.of(goal, ("open[door,cabinet]", "pick[block]", "place[block,tray]"), task.object_descriptions(),
                                 domain.symbols(task, poses))
    assert [format_skeleton(s) for s in PddlProposer().propose(problem, (), 4)] == ["open[door,cabinet] -> pick[block] -> place[block,tray]"]
    opened = dict(poses)
    turn = np.eye(4)
    turn[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # a quarter turn about the hinge's vertical
    opened["door"] = opened["door"] @ turn
    already = PlanningProblem.of(goal, ("open[door,cabinet]", "pick[block]", "place[block,tray]"),
                                 task.object_descriptions(), domain.symbols(task, opened))
    assert "(opened cabinet)" in already.symbols.facts
    assert [format_skeleton(s) for s in PddlProposer().propose(already, (), 1)] == ["pick[block] -> place[block,tray]"]


def test_without_symbols_or_with_an_unknown_goal():
    bare = PlanningProblem.of("hang(mug_short, ?)", MUG_SKILLS)
    with pytest.raises(BadInputError, match="no symbolic domain"):
        PddlProposer().propose(bare, (), 1)
    problem = _mug_problem("sc")
    unknown = PlanningProblem(problem.goal.replace("mug_tall, ?", "mug_tall, tree"), problem.skills, problem.entities, problem.symbols)
    assert problem_pddl(unknown, problem.symbols) is None and PddlProposer().propose(unknown, (), 2) == ()


def test_the_problem_text_offers_the_learned_calls():
    text = problem_pddl(_mug_problem("sc"), _mug_problem("sc").symbols)
    assert "(can-place mug_short peg_low_1)" in text and "(can-place mug_tall peg_low_1)" not in text
    assert "(:goal (and (hang-any mug_short) (hang-any mug_tall)))" in text
    json.dumps(text)


def test_a_hung_mug_is_classified_as_hung():
    domain = MugTreeDomain()
    task = domain.task(2, "sc", domain.trial_goal(2, "sc"))
    hung = dict(initial_poses(task.scene))
    # where the twin left the short mug at the end of the scripted demonstration of layout 2 (hung on peg_low_1)
    hung["mug_short"] = pose_to_matrix(np.array([0.514, 0.186, 0.052, 0.587, -0.43, -0.294, -0.62]))
    facts = domain.symbols(task, hung).facts
    assert "(hang mug_short peg_low_1)" in facts and "(free peg_low_1)" not in facts and "(ontable mug_short)" not in facts
    assert "(ontable mug_tall)" in facts
    problem = PlanningProblem.of("hang(mug_tall, ?)", MUG_SKILLS, task.object_descriptions(), domain.symbols(task, hung))
    text = problem_pddl(problem, problem.symbols)
    assert "(hang mug_short peg_low_1)" in text and "(free peg_low_1)" not in text
