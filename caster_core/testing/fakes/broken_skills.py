"""Deliberately broken skill fakes: each breaks exactly one skill sampler or effect model check
(see :data:`SKILL_INTENDED_FAILURES`); :mod:`caster_core.testing.fakes.broken` lists them with
the other broken fakes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.plugin import PluginSpec
from caster_core.skills import SkillQuery
from caster_core.testing.fakes.skills import (
    FAKE_EFFECT_MODEL,
    FAKE_SKILL_SAMPLER,
    FakeEffectModel,
    FakeSkillSampler,
)

F = NDArray[np.float64]


def _broken(honest: PluginSpec, name: str, factory: type, summary: str) -> PluginSpec:
    return PluginSpec(kind=honest.kind, name=name, factory=factory, config=honest.config, summary=f"Broken on purpose: {summary}")


class _InsertionOrder:
    """Lists its skills in the order fit met them."""

    def skills(self) -> tuple[str, ...]:
        return tuple(self._rows)  # type: ignore[attr-defined]


class _IgnoresSeed:
    """Draws its noise from a fixed generator, whatever the seed."""

    def _replay(self, query: SkillQuery, num_samples: int, seed: int, index: int | None = None) -> F:
        return super()._replay(query, num_samples, 0, index)  # type: ignore[misc]


class _SavesFirstSkill:
    """Writes only the first skill to the file."""

    def save(self, path: Path) -> None:
        key = self.skills()[0]  # type: ignore[attr-defined]
        with open(path, "wb") as handle:
            np.savez(handle, skills=np.array(json.dumps([key])), centroids_0=self._centroids[key], rows_0=self._rows[key])  # type: ignore[attr-defined]


class _KeyError:
    """Looks the skill up in a plain dict: an unknown one is a bare KeyError."""

    def _known(self, key: str) -> None:
        self._rows[key]  # type: ignore[attr-defined]  # noqa: B018 - the lookup is the bug


class _PointBlind:
    """Replays the skill's first training example, whatever the points."""

    def _replay(self, query: SkillQuery, num_samples: int, seed: int, index: int | None = None) -> F:
        self._known(query.skill)  # type: ignore[attr-defined]
        return super()._replay(query, num_samples, seed, 0)  # type: ignore[misc]


class BrokenUnsortedSkillSampler(_InsertionOrder, FakeSkillSampler):
    pass


class BrokenFloat32SkillSampler(FakeSkillSampler):
    """Returns float32 actions."""

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> NDArray[np.float32]:
        return super().sample(query, num_samples, seed).astype(np.float32)


class BrokenSeedIgnoringSkillSampler(_IgnoresSeed, FakeSkillSampler):
    pass


class BrokenSaveSkillSampler(_SavesFirstSkill, FakeSkillSampler):
    pass


class BrokenKeyErrorSkillSampler(_KeyError, FakeSkillSampler):
    pass


class BrokenPointBlindSkillSampler(_PointBlind, FakeSkillSampler):
    pass


class BrokenUnsortedEffectModel(_InsertionOrder, FakeEffectModel):
    pass


class BrokenSqueezedEffectModel(FakeEffectModel):
    """Drops the sample axis when asked for one sample: (E, 9)."""

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        out = super().predict(query, num_samples, seed)
        return out[0] if num_samples == 1 else out


class BrokenSeedIgnoringEffectModel(_IgnoresSeed, FakeEffectModel):
    pass


class BrokenSaveEffectModel(_SavesFirstSkill, FakeEffectModel):
    pass


class BrokenKeyErrorEffectModel(_KeyError, FakeEffectModel):
    pass


class BrokenPointBlindEffectModel(_PointBlind, FakeEffectModel):
    pass


BROKEN_UNSORTED_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_unsorted", BrokenUnsortedSkillSampler,
                                        "skills() in the order fit met them.")
BROKEN_FLOAT32_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_float32", BrokenFloat32SkillSampler,
                                       "float32 actions.")
BROKEN_SEED_IGNORING_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_seed_ignored", BrokenSeedIgnoringSkillSampler,
                                             "the same noise for every seed.")
BROKEN_SAVE_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_save", BrokenSaveSkillSampler,
                                    "save writes only the first skill.")
BROKEN_KEYERROR_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_keyerror", BrokenKeyErrorSkillSampler,
                                        "an unknown skill is a bare KeyError.")
BROKEN_POINT_BLIND_SKILL_SAMPLER = _broken(FAKE_SKILL_SAMPLER, "broken_fake_skill_sampler_point_blind", BrokenPointBlindSkillSampler,
                                           "replays the first example whatever the points.")
BROKEN_UNSORTED_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_unsorted", BrokenUnsortedEffectModel,
                                       "skills() in the order fit met them.")
BROKEN_SQUEEZED_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_squeezed", BrokenSqueezedEffectModel,
                                       "(E, 9) for one sample, without the sample axis.")
BROKEN_SEED_IGNORING_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_seed_ignored", BrokenSeedIgnoringEffectModel,
                                            "the same noise for every seed.")
BROKEN_SAVE_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_save", BrokenSaveEffectModel,
                                   "save writes only the first skill.")
BROKEN_KEYERROR_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_keyerror", BrokenKeyErrorEffectModel,
                                       "an unknown skill is a bare KeyError.")
BROKEN_POINT_BLIND_EFFECT_MODEL = _broken(FAKE_EFFECT_MODEL, "broken_fake_effect_model_point_blind", BrokenPointBlindEffectModel,
                                          "replays the first example whatever the points.")

SKILL_INTENDED_FAILURES: dict[str, str] = {
    BROKEN_UNSORTED_SKILL_SAMPLER.name: "skill_sampler.fit_lists_skills",
    BROKEN_FLOAT32_SKILL_SAMPLER.name: "skill_sampler.samples_have_shape",
    BROKEN_SEED_IGNORING_SKILL_SAMPLER.name: "skill_sampler.deterministic",
    BROKEN_SAVE_SKILL_SAMPLER.name: "skill_sampler.save_load_round_trip",
    BROKEN_KEYERROR_SKILL_SAMPLER.name: "skill_sampler.unknown_skill_is_clear_error",
    BROKEN_POINT_BLIND_SKILL_SAMPLER.name: "skill_sampler.learns_training_data",
    BROKEN_UNSORTED_EFFECT_MODEL.name: "effect_model.fit_lists_skills",
    BROKEN_SQUEEZED_EFFECT_MODEL.name: "effect_model.predictions_have_shape",
    BROKEN_SEED_IGNORING_EFFECT_MODEL.name: "effect_model.deterministic",
    BROKEN_SAVE_EFFECT_MODEL.name: "effect_model.save_load_round_trip",
    BROKEN_KEYERROR_EFFECT_MODEL.name: "effect_model.unknown_skill_is_clear_error",
    BROKEN_POINT_BLIND_EFFECT_MODEL.name: "effect_model.learns_training_data",
}
"""Broken skill fake's spec name -> the one check it must fail."""

BROKEN_SKILL_SPECS: tuple[PluginSpec, ...] = tuple(
    spec for spec in globals().copy().values() if isinstance(spec, PluginSpec) and spec.name in SKILL_INTENDED_FAILURES
)
"""Every broken skill fake's spec."""
