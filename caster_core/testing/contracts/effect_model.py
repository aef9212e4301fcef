"""Checks for EffectModels, on the synthetic skills of :mod:`caster_core.testing.skill_fixtures`:
``reach[cube,plate]`` (nothing moves) and ``push[box,table]`` (the box slides to a goal and
turns by a known angle), six examples each, two entities.

The checks fit on those examples with seed 0, sharing fits as the skill sampler checks do.
"""

from __future__ import annotations

import numpy as np

from caster_core.plugin import Kind
from caster_core.skills import EFFECT_SIZE, SkillQuery
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.contracts.skill_common import (
    examples,
    first_of,
    fitted,
    keys,
    require_deterministic,
    require_rows,
    require_save_load,
    require_unknown_skill_error,
)
from caster_core.testing.skill_fixtures import apply_effect

LEARN_TOLERANCE_M = 0.03
"""Largest median distance (m) between where the predicted effect puts entity 0's point
centroid and where the training example's effect puts it, in :func:`learns_training_data`
(pushed boxes start up to 0.3 m from their goal, so a model that ignores the points misses)."""

LEARN_CASES = 3
"""Training examples per skill that :func:`learns_training_data` queries."""


@contract(Kind.EFFECT_MODEL)
def fit_lists_skills(ctx: CheckContext) -> None:
    """A fresh effect model has no skills; after fit, skills() lists every key of the examples, sorted."""
    before = tuple(ctx.build().skills())
    require(before == (), f"a fresh effect model lists skills {before}")
    model = fitted(ctx)
    found = tuple(model.skills())
    require(found == keys(examples()), f"skills() after fit is {found}, expected {keys(examples())} (every key, sorted)")


@contract(Kind.EFFECT_MODEL)
def predictions_have_shape(ctx: CheckContext) -> None:
    """predict returns finite float64 (num_samples, E, 9) effect rows for every skill."""
    model = fitted(ctx)
    found = examples()
    for key in keys(found):
        example = first_of(found, key)
        for count in (1, 3):
            out = model.predict(SkillQuery.of(example), count, 0)
            require_rows(out, (count, len(example.entities), EFFECT_SIZE), f"'{key}' predict({count})")


@contract(Kind.EFFECT_MODEL)
def deterministic(ctx: CheckContext) -> None:
    """Same examples and seed -> the same predictions, twice and from a second fit; another seed differs."""
    require_deterministic(ctx, lambda model, query, n, seed: model.predict(query, n, seed), "predict")


@contract(Kind.EFFECT_MODEL)
def save_load_round_trip(ctx: CheckContext) -> None:
    """save, then load into a fresh instance: the same skills and the same predictions."""
    require_save_load(ctx, lambda model, query, n, seed: model.predict(query, n, seed), "effects.file", "predict")


@contract(Kind.EFFECT_MODEL)
def unknown_skill_is_clear_error(ctx: CheckContext) -> None:
    """Predicting an unknown skill is a BadInputError naming it and the known skills."""
    model = fitted(ctx)
    require_unknown_skill_error(lambda query: model.predict(query, 2, 0), keys(examples()), "predict of an unknown skill")


@contract(Kind.EFFECT_MODEL)
def learns_training_data(ctx: CheckContext) -> None:
    """Queried with a training example, the predicted effect moves entity 0 where that example's effect does."""
    model = fitted(ctx)
    found = examples()
    misses = []
    for key in keys(found):
        for example in [e for e in found if e.skill == key][:LEARN_CASES]:
            points = example.points[example.point_entity == 0].astype(np.float64)
            truth = apply_effect(example.effects[0], points).mean(axis=0)
            out = np.asarray(model.predict(SkillQuery.of(example), 8, 1), dtype=np.float64)
            ends = np.stack([apply_effect(row[0], points).mean(axis=0) for row in out])
            error = float(np.median(np.linalg.norm(ends - truth, axis=-1)))
            if not error <= LEARN_TOLERANCE_M:
                misses.append(f"{example.source}: {error:.3f} m")
    require(not misses, f"predicted effects move entity 0 more than {LEARN_TOLERANCE_M} m from the training example's: {misses}")
