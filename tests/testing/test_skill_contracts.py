"""The skill sampler and effect model contracts: the fixture skills are what they claim, the
honest replay fakes pass every check (the broken ones are run by test_contract_suite.py)."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.plugin import PluginSpec
from caster_core.skills import SkillQuery, rotation_from_6d
from caster_core.testing import check_plugin
from caster_core.testing.fakes import fake_specs
from caster_core.testing.fakes.broken import BROKEN_SPECS, INTENDED_FAILURES
from caster_core.testing.fakes.skills import FAKE_EFFECT_MODEL, FAKE_SKILL_SAMPLER
from caster_core.testing.skill_fixtures import (
    IDENTITY_EFFECT,
    PUSH_GOAL_XY_M,
    PUSH_KEY,
    PUSH_TURN_RAD,
    REACH_HEIGHT_M,
    REACH_KEY,
    apply_effect,
    skill_examples,
)


def test_fixture_skills_do_what_they_say():
    examples = skill_examples(per_skill=4, horizon=12, num_points=90, seed=5)
    assert [e.skill for e in examples[:4]] == [REACH_KEY, PUSH_KEY, REACH_KEY, PUSH_KEY]
    again = skill_examples(per_skill=4, horizon=12, num_points=90, seed=5)
    assert all(np.array_equal(a.points, b.points) and np.array_equal(a.actions, b.actions) for a, b in zip(examples, again, strict=True))
    for e in examples:
        assert e.points.shape == (90, 3) and e.actions.shape == (12, 10) and e.effects.shape == (2, 9)
        first = e.points[e.point_entity == 0].astype(np.float64)
        if e.skill == REACH_KEY:
            assert np.allclose(e.actions[-1, :3], first.mean(axis=0) + [0, 0, REACH_HEIGHT_M])
            assert np.allclose(e.effects, IDENTITY_EFFECT)
            assert e.actions[0, 9] == 0 and e.actions[-1, 9] == 1
        else:
            moved = apply_effect(e.effects[0], first)
            assert np.allclose(moved.mean(axis=0)[:2], PUSH_GOAL_XY_M)
            assert np.allclose(rotation_from_6d(e.effects[0, 3:9])[:2, 0], [np.cos(PUSH_TURN_RAD), np.sin(PUSH_TURN_RAD)])
            assert np.allclose(e.effects[1], IDENTITY_EFFECT)
    finals = np.stack([e.actions[-1, :3] for e in examples if e.skill == REACH_KEY])
    assert np.linalg.norm(finals[:, None] - finals[None], axis=-1).max() > 0.1  # the points decide where a reach ends


@pytest.mark.parametrize("spec", [FAKE_SKILL_SAMPLER, FAKE_EFFECT_MODEL], ids=lambda s: s.name)
def test_honest_skill_fake_passes_every_check(spec: PluginSpec) -> None:
    report = check_plugin(spec)
    own = [r.check for r in report.results if r.check.startswith(f"{spec.kind.value}.")]
    assert len(own) == 6, own
    assert report.passed, "\n".join(f"{r.check}: {r.message}" for r in report.failed)
    slow = [(r.check, round(r.duration_s, 3)) for r in report.results if r.duration_s > 1.0]
    assert not slow, f"checks over 1 s: {slow}"


def test_every_skill_check_has_a_broken_fake_and_the_fakes_are_listed():
    broken = {INTENDED_FAILURES[s.name] for s in BROKEN_SPECS if s.kind in (FAKE_SKILL_SAMPLER.kind, FAKE_EFFECT_MODEL.kind)}
    for spec in (FAKE_SKILL_SAMPLER, FAKE_EFFECT_MODEL):
        own = {r.check for r in check_plugin(spec).results if r.check.startswith(f"{spec.kind.value}.")}
        assert own <= broken, f"checks no broken fake fails: {sorted(own - broken)}"
    names = {s.name for s in fake_specs()}
    assert {"fake_skill_sampler", "fake_effect_model"} <= names


def test_fake_replays_the_nearest_example(tmp_path):
    examples = skill_examples(per_skill=3)
    sampler = FAKE_SKILL_SAMPLER.create({"noise_m": 0.0})
    sampler.fit(examples, 0, tmp_path)
    for e in examples:
        assert np.array_equal(sampler.sample(SkillQuery.of(e), 2, 0)[0], e.actions)
