"""What the skill sampler and effect model checks share: the fixture examples, a fitted
instance, and the shape and unknown-skill checks. Registers no check itself.

Fitting is the slow part of these checks (a learning plugin trains on it), so the checks that
only read a fitted model share one fit per plugin and config within a process
(:func:`fitted`). That is sound because a fit is a function of the config, the examples and the
seed, which ``deterministic`` checks with a second, fresh fit (:func:`fresh_fit`); every check
that changes an instance (``load``) builds a fresh one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from caster_core.errors import BadInputError
from caster_core.skills import SkillExample, SkillQuery
from caster_core.testing.contracts.base import CheckContext, ContractFailure, require
from caster_core.testing.skill_fixtures import skill_examples

FIT_SEED = 0
"""The seed every check fits with."""

UNKNOWN_KEY = "juggle[cube,plate]"
"""A skill key no fixture has."""


def examples() -> tuple[SkillExample, ...]:
    """The fixture examples the checks fit on (two skills, six examples each)."""
    return skill_examples(per_skill=6, horizon=16, num_points=300, seed=0)


def keys(found: tuple[SkillExample, ...]) -> tuple[str, ...]:
    return tuple(sorted({e.skill for e in found}))


def first_of(found: tuple[SkillExample, ...], key: str) -> SkillExample:
    return next(e for e in found if e.skill == key)


_FITTED: dict[tuple[str, str, str, str], Any] = {}
_FITTED_KEPT = 8


def fresh_fit(ctx: CheckContext, name: str = "fit") -> Any:
    """A fresh instance fitted on :func:`examples` with :data:`FIT_SEED`, its checkpoints in
    its own subfolder of the check's folder."""
    model = ctx.build()
    folder = ctx.folder / name
    folder.mkdir(parents=True, exist_ok=True)
    model.fit(examples(), FIT_SEED, folder)
    return model


def fitted(ctx: CheckContext) -> Any:
    """The instance of this plugin and config fitted on :func:`examples` with
    :data:`FIT_SEED`: fitted by the first check that asks, shared by the later ones (the
    last few plugins and configs are kept)."""
    spec = ctx.spec
    key = (spec.kind.value, spec.name, repr(spec.factory), ctx.config.model_dump_json())
    if key not in _FITTED:
        while len(_FITTED) >= _FITTED_KEPT:
            _FITTED.pop(next(iter(_FITTED)))
        _FITTED[key] = fresh_fit(ctx)
    return _FITTED[key]


def require_rows(out: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``out`` must be a finite float64 ndarray of ``shape``."""
    require(isinstance(out, np.ndarray), f"{what}: returned a {type(out).__name__}, not a numpy array")
    require(out.dtype == np.float64, f"{what}: dtype {out.dtype}, expected float64")
    require(out.shape == shape, f"{what}: shape {out.shape}, expected {shape}")
    require(bool(np.isfinite(out).all()), f"{what}: {int((~np.isfinite(out)).sum())} values are not finite")
    return out


def require_unknown_skill_error(call: Callable[[SkillQuery], Any], known: tuple[str, ...], what: str) -> None:
    """``call`` on a query of :data:`UNKNOWN_KEY` must raise a BadInputError whose message and
    hint name that key and every known key."""
    example = examples()[0]
    query = SkillQuery(UNKNOWN_KEY, example.points, example.point_entity, example.start)
    try:
        call(query)
    except BadInputError as exc:
        text = f"{exc} {exc.hint}"
        missing = [word for word in (UNKNOWN_KEY, *known) if word not in text]
        require(not missing, f"{what}: the error does not name {missing}: {exc} (hint: {exc.hint})")
        return
    except Exception as exc:  # noqa: BLE001 - any other error is the failure reported
        raise ContractFailure(f"{what}: raised {type(exc).__name__}: {exc}, not a BadInputError naming the skill") from exc
    raise ContractFailure(f"{what}: no error for the unknown skill '{UNKNOWN_KEY}'")


Draw = Callable[[Any, SkillQuery, int, int], Any]
"""How a check asks a model for rows: ``draw(model, query, count, seed)`` (``sample`` or ``predict``)."""


def require_deterministic(ctx: CheckContext, draw: Draw, what: str) -> None:
    """The same rows from two calls with one seed and from a second fit; other rows for another seed."""
    found = examples()
    first, second = fitted(ctx), fresh_fit(ctx, "second")
    for key in keys(found):
        query = SkillQuery.of(first_of(found, key))
        a = np.asarray(draw(first, query, 4, 7))
        require(np.array_equal(a, np.asarray(draw(first, query, 4, 7))), f"'{key}': two {what} calls with seed 7 differ")
        require(np.array_equal(a, np.asarray(draw(second, query, 4, 7))), f"'{key}': two fits with the same seed {what} differently")
        require(not np.array_equal(a, np.asarray(draw(first, query, 4, 8))), f"'{key}': seeds 7 and 8 give the same {what} rows")


def require_save_load(ctx: CheckContext, draw: Draw, file_name: str, what: str) -> None:
    """save, then load into a fresh instance: the same skills and the same rows."""
    model = fitted(ctx)
    path = ctx.folder / file_name
    model.save(path)
    require(path.is_file(), f"save did not write the file {path}")
    loaded = ctx.build()
    loaded.load(path)
    require(tuple(loaded.skills()) == tuple(model.skills()), f"loaded skills {tuple(loaded.skills())}, saved {tuple(model.skills())}")
    found = examples()
    for key in keys(found):
        query = SkillQuery.of(first_of(found, key))
        same = np.array_equal(np.asarray(draw(model, query, 3, 5)), np.asarray(draw(loaded, query, 3, 5)))
        require(same, f"'{key}': the loaded model's {what} differs from the saved one's")
