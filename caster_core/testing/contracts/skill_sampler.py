"""Checks for SkillSamplers, on the synthetic skills of :mod:`caster_core.testing.skill_fixtures`
(``reach[cube,plate]`` and ``push[box,table]``, six examples each, 16 action rows).

The checks fit on those examples with seed 0: one fit per plugin and config shared by the checks
that only read it, and a second, fresh one in :func:`deterministic` (see
:mod:`~caster_core.testing.contracts.skill_common`). A learning plugin's ``check_config``
should train just enough for :func:`learns_training_data` and no more.
"""

from __future__ import annotations

import numpy as np

from caster_core.plugin import Kind
from caster_core.skills import ACTION_SIZE, SkillQuery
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
from caster_core.testing.skill_fixtures import final_positions

LEARN_TOLERANCE_M = 0.03
"""Largest median distance (m) from the sampled final TCP positions to the queried training
example's final position in :func:`learns_training_data` (the reach examples' finals lie up
to 0.22 m apart, so a sampler that ignores the points misses by more)."""

LEARN_CASES = 3
"""Training examples per skill that :func:`learns_training_data` queries."""


@contract(Kind.SKILL_SAMPLER)
def fit_lists_skills(ctx: CheckContext) -> None:
    """A fresh sampler has no skills; after fit, skills() lists every key of the examples, sorted."""
    before = tuple(ctx.build().skills())
    require(before == (), f"a fresh sampler lists skills {before}")
    sampler = fitted(ctx)
    found = tuple(sampler.skills())
    require(found == keys(examples()), f"skills() after fit is {found}, expected {keys(examples())} (every key, sorted)")


@contract(Kind.SKILL_SAMPLER)
def samples_have_shape(ctx: CheckContext) -> None:
    """sample returns finite float64 (num_samples, H, 10) action rows for every skill."""
    sampler = fitted(ctx)
    found = examples()
    for key in keys(found):
        example = first_of(found, key)
        for count in (1, 3):
            out = sampler.sample(SkillQuery.of(example), count, 0)
            require_rows(out, (count, example.horizon, ACTION_SIZE), f"'{key}' sample({count})")


@contract(Kind.SKILL_SAMPLER)
def deterministic(ctx: CheckContext) -> None:
    """Same examples and seed -> the same samples, twice and from a second fit; another sample seed differs."""
    require_deterministic(ctx, lambda model, query, n, seed: model.sample(query, n, seed), "sample")


@contract(Kind.SKILL_SAMPLER)
def save_load_round_trip(ctx: CheckContext) -> None:
    """save, then load into a fresh instance: the same skills and the same samples."""
    require_save_load(ctx, lambda model, query, n, seed: model.sample(query, n, seed), "sampler.file", "sample")


@contract(Kind.SKILL_SAMPLER)
def unknown_skill_is_clear_error(ctx: CheckContext) -> None:
    """Sampling an unknown skill is a BadInputError naming it and the known skills."""
    sampler = fitted(ctx)
    require_unknown_skill_error(lambda query: sampler.sample(query, 2, 0), keys(examples()), "sample of an unknown skill")


@contract(Kind.SKILL_SAMPLER)
def learns_training_data(ctx: CheckContext) -> None:
    """Queried with a training example, the sampled trajectories end near that example's end."""
    sampler = fitted(ctx)
    found = examples()
    misses = []
    for key in keys(found):
        for example in [e for e in found if e.skill == key][:LEARN_CASES]:
            out = np.asarray(sampler.sample(SkillQuery.of(example), 8, 1), dtype=np.float64)
            error = float(np.median(np.linalg.norm(final_positions(out) - example.actions[-1, :3], axis=-1)))
            if not error <= LEARN_TOLERANCE_M:
                misses.append(f"{example.source}: {error:.3f} m")
    require(not misses, f"sampled final positions miss the training example's by more than {LEARN_TOLERANCE_M} m: {misses}")
