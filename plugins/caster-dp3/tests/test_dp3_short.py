"""``dp3_short`` (DP3-SHORT): the contracts on the tiny config, one policy per skill the
temporal segmenter finds, and the progress heads handing over from skill to skill. Needs torch
and the ``contact`` temporal segmenter (caster-temporal)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.contracts.policy import PROMPT, demonstrations, observations
from caster_dp3.specs import DP3_SHORT, POLICY_CHECK_CONFIG

pytest.importorskip("torch", reason="needs caster-dp3[models]: the full set-up (requirements/full.txt)")
pytest.importorskip("caster_temporal", reason="needs the contact temporal segmenter (caster-temporal)")

PICK, PLACE = "pick[block]", "place[block,bowl]"


@pytest.mark.slow  # two skills fitted twice: about 15 s on 2 idle cores; `caster plugins check dp3_short` runs it in CI
@parametrize_with_contracts(DP3_SHORT)
def test_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201 - a DP3ShortPolicy
    policy = DP3_SHORT.create({**POLICY_CHECK_CONFIG, "iterations": 2})
    policy.fit(demonstrations(), 0, tmp_path_factory.mktemp("short"))
    return policy


def test_one_policy_per_segmented_skill_in_the_demonstrated_order(short, tmp_path: Path) -> None:
    assert short.skills() == (PICK, PLACE)
    short.reset(PROMPT, 0)
    assert short.running() == PICK  # no skills given: the first demonstration's order
    with pytest.raises(BadInputError, match="no learned skill juggle"):
        short.reset(PROMPT, 0, ("juggle[block]",))
    short.save(tmp_path / "short.bin")
    loaded = DP3_SHORT.create({**POLICY_CHECK_CONFIG, "iterations": 2})
    loaded.load(tmp_path / "short.bin")
    loaded.reset(PROMPT, 0)
    assert loaded.skills() == (PICK, PLACE) and loaded.running() == PICK


def test_a_skill_ends_when_its_progress_head_says_so(short, monkeypatch: pytest.MonkeyPatch) -> None:
    heads = {PICK: iter([0.4, 0.97]), PLACE: iter([0.2, 0.99])}
    asked: list[str] = []

    def draw(key, observation):  # noqa: ANN001, ANN202 - the progress heads scripted
        asked.append(key)
        return np.repeat(np.eye(4)[None], 8, axis=0), np.zeros(8), next(heads[key])

    monkeypatch.setattr(short, "_draw", draw)
    short.reset(PROMPT, 0, (PICK, PLACE))
    first, second, third = (short.act(o) for o in observations()[:3])
    assert not first.done and not second.done and third.done
    # the pick ended at the second step: the place acted on that same observation
    assert asked == [PICK, PICK, PLACE, PLACE]
    assert short.running() == PLACE
