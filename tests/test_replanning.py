"""caster_core.replanning: where a round's run of a plan ends."""

from __future__ import annotations

import numpy as np

from caster_core.planning import SkillCall
from caster_core.replanning import until_hand_empty
from caster_core.skill_planning import PlannedSkill


def _step(key: str, grip: list[float]) -> PlannedSkill:
    n = len(grip)
    return PlannedSkill(SkillCall.parse(key), key, 0, None, np.zeros((n, 7)), np.arange(n, dtype=float), np.asarray(grip), {})


def test_a_round_runs_up_to_the_first_skill_that_lets_go() -> None:
    pick = _step("pick[mug]", [0.0, 0.0, 0.03, 0.37])  # ends as the fingers start to close
    place = _step("place[mug,peg]", [1.0, 1.0, 0.4, 0.0])
    again = _step("pick[cup]", [0.0, 0.2])
    assert until_hand_empty([pick, place, again]) == (pick, place)
    assert until_hand_empty([again, pick]) == (again, pick)  # nothing lets go: all of it
    assert until_hand_empty([]) == ()
