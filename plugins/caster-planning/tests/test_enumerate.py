"""``enumerate``: the contract suite, the stated order, pruning, and four mugs staying cheap."""

from __future__ import annotations

import time

import pytest

from caster_core.errors import BadInputError
from caster_core.planning import PlanningProblem, SkillCall, format_skeleton, parse_goal, starts_with
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fakes.planning import FAKE_SKELETON_PROPOSER
from caster_planning.enumerate import EnumerateProposer
from caster_planning.specs import ENUMERATE, EnumerateConfig

MUGS = ("mug_short", "mug_short_2", "mug_tall", "mug_tall_2")
PEGS = ("peg_high_1", "peg_high_2", "peg_low_1", "peg_low_2")
FOUR_MUGS = [f"pick[{m}]" for m in MUGS] + [f"place[{m},{p}]" for m in MUGS for p in PEGS]


@parametrize_with_contracts(ENUMERATE)
def test_enumerate_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def _names(skeletons) -> list[str]:  # noqa: ANN001
    return [format_skeleton(s) for s in skeletons]


def test_the_door_comes_first_once_the_pick_alone_has_failed():
    problem = PlanningProblem.of("fetch(block, tray)", ["pick[block]", "place[block,tray]", "open[door,cabinet]", "place[block,shelf]"])
    proposer = EnumerateProposer()
    assert _names(proposer.propose(problem, (), 8)) == [
        "pick[block] -> place[block,tray]",
        "open[door,cabinet] -> pick[block] -> place[block,tray]",
    ]
    failed = (proposer.propose(problem, (), 1)[0][:1],)
    assert _names(proposer.propose(problem, failed, 8)) == ["open[door,cabinet] -> pick[block] -> place[block,tray]"]
    assert EnumerateProposer(EnumerateConfig(max_extra_calls=0)).propose(problem, failed, 8) == ()


def test_order_is_goal_order_then_targets_sorted():
    problem = PlanningProblem.of("hang(mug_tall, peg_high_1) & hang(mug_short, ?)",
                                 ["pick[mug_short]", "pick[mug_tall]", "place[mug_short,peg_low_1]", "place[mug_short,peg_low_2]",
                                  "place[mug_tall,peg_high_1]"])
    assert _names(EnumerateProposer().propose(problem, (), 8)) == [
        "pick[mug_tall] -> place[mug_tall,peg_high_1] -> pick[mug_short] -> place[mug_short,peg_low_1]",
        "pick[mug_tall] -> place[mug_tall,peg_high_1] -> pick[mug_short] -> place[mug_short,peg_low_2]",
        "pick[mug_short] -> place[mug_short,peg_low_1] -> pick[mug_tall] -> place[mug_tall,peg_high_1]",
        "pick[mug_short] -> place[mug_short,peg_low_2] -> pick[mug_tall] -> place[mug_tall,peg_high_1]",
    ]


def test_same_skeletons_as_brute_force_without_extras():
    problem = PlanningProblem.of("hang(mug_short, ?) & hang(mug_tall, ?)", FOUR_MUGS)
    ours = EnumerateProposer(EnumerateConfig(max_extra_calls=0)).propose(problem, (), 10_000)
    brute = FAKE_SKELETON_PROPOSER.create().propose(problem, (), 10_000)
    assert len(ours) == len(brute) == 2 * 4 * 4 and set(ours) == set(brute)


def test_four_mugs_a_failed_prefix_cuts_its_whole_subtree_cheaply():
    goal = " & ".join(f"hang({m}, ?)" for m in MUGS)
    problem = PlanningProblem.of(goal, FOUR_MUGS)
    proposer = EnumerateProposer()
    total = 4 * 3 * 2 * 1 * 4 ** 4  # orders x target choices
    everything = proposer.propose(problem, (), 10_000)
    assert len(everything) == total and len(set(everything)) == total
    # the tall mugs fail on the low pegs: cut every prefix that hangs one there
    tall_low = [(SkillCall.parse(f"pick[{m}]"), SkillCall.parse(f"place[{m},{p}]")) for m in MUGS[2:] for p in PEGS[2:]]
    began = time.perf_counter()
    first = proposer.propose(problem, tall_low, 1)[0]
    assert time.perf_counter() - began < 0.5
    assert not any(starts_with(first, f) for f in tall_low)
    assert _names([first[:2]]) == ["pick[mug_short] -> place[mug_short,peg_high_1]"]
    # deeper failures (the second mug's place after a given first) leave the other branches
    deep = [first[:4]]
    again = proposer.propose(problem, deep, 3)
    assert all(not starts_with(s, deep[0]) for s in again) and all(s[:2] == first[:2] for s in again)


def test_goal_words_are_checked():
    with pytest.raises(BadInputError, match="not VERB"):
        parse_goal("hang mug on peg")
    with pytest.raises(BadInputError, match="more than one atom"):
        parse_goal("hang(mug, peg_1) & hang(mug, peg_2)")
    with pytest.raises(BadInputError, match="not in the scene"):
        PlanningProblem.of("hang(cup, peg)", ["pick[cup]"], {"mug": "a mug", "peg": "a peg"})
    with pytest.raises(BadInputError, match="NAME"):
        SkillCall.parse("pick(mug)")
    assert [str(a) for a in parse_goal("hang(a, ?) & fetch(b, tray)")] == ["hang(a, ?)", "fetch(b, tray)"]
    assert parse_goal("hang(a, b)")[0].target == "b" and parse_goal("hang(a, ?)")[0].target is None
