"""A fake SkillSampler and a fake EffectModel: nearest-neighbour replay of a training example.

Both remember, per skill, every training example's per-entity point centroids and its action
rows (sampler) or effect rows (effect model). Asked about a query, they pick the example whose
centroids are nearest to the query's and return its rows, each sample with its own seeded
noise on the positions (sampler) or translations (effect model). numpy only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.errors import BadInputError
from caster_core.plugin import Kind, PluginSpec
from caster_core.skills import SkillExample, SkillQuery
from caster_core.specs import PluginConfig

F = NDArray[np.float64]


class FakeReplayConfig(PluginConfig):
    noise_m: float = Field(default=0.002, ge=0, description="Standard deviation (m) of the seeded noise added to each sample's positions.")


def entity_centroids(points: NDArray[np.floating], labels: NDArray[np.integer], count: int) -> F:
    """``(count, 3)`` the centroid of each entity's points; NaN for an entity without points."""
    points = np.asarray(points, dtype=np.float64)
    out = np.full((count, 3), np.nan)
    for entity in range(count):
        mine = points[np.asarray(labels) == entity]
        if len(mine):
            out[entity] = mine.mean(axis=0)
    return out


class _Replay:
    """What both fakes share; :meth:`_rows` says which rows of an example they replay."""

    what = "skill"

    def __init__(self, config: FakeReplayConfig) -> None:
        self.config = config
        self._centroids: dict[str, F] = {}  # skill -> (K, E, 3)
        self._rows: dict[str, F] = {}  # skill -> (K, R, C)

    @staticmethod
    def _rows_of(example: SkillExample) -> F:
        raise NotImplementedError

    def fit(self, examples: Sequence[SkillExample], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        grouped: dict[str, list[SkillExample]] = {}
        for example in examples:
            grouped.setdefault(example.skill, []).append(example)
        for key, group in grouped.items():
            count = len(group[0].entities)
            self._centroids[key] = np.stack([entity_centroids(e.points, e.point_entity, count) for e in group])
            self._rows[key] = np.stack([self._rows_of(e) for e in group])
            if progress is not None:
                progress({"skill": key, "iteration": 1, "iterations": 1, "loss": 0.0, "elapsed_s": 0.0})

    def skills(self) -> tuple[str, ...]:
        return tuple(sorted(self._rows))

    def _known(self, key: str) -> None:
        if key not in self._rows:
            raise BadInputError(
                f"no {self.what} model for skill '{key}'",
                f"known skills: {', '.join(self.skills()) or 'none (fit or load first)'}",
            )

    def _nearest(self, query: SkillQuery) -> int:
        self._known(query.skill)
        stored = self._centroids[query.skill]
        asked = entity_centroids(query.points, query.point_entity, stored.shape[1])
        seen = ~np.isnan(asked[:, 0])
        distance = np.linalg.norm(stored[:, seen] - asked[seen], axis=-1).sum(axis=-1)
        return int(np.argmin(distance))

    def _replay(self, query: SkillQuery, num_samples: int, seed: int, index: int | None = None) -> F:
        chosen = self._nearest(query) if index is None else index
        rows = self._rows[query.skill][chosen]
        out = np.repeat(rows[None], num_samples, axis=0)
        rng = np.random.default_rng(seed)
        out[..., :3] += rng.normal(0.0, self.config.noise_m, size=out[..., :3].shape)
        return out

    def save(self, path: Path) -> None:
        keys = self.skills()
        arrays = {f"centroids_{i}": self._centroids[k] for i, k in enumerate(keys)}
        arrays |= {f"rows_{i}": self._rows[k] for i, k in enumerate(keys)}
        with open(path, "wb") as handle:
            np.savez(handle, skills=np.array(json.dumps(list(keys))), **arrays)

    def load(self, path: Path) -> None:
        with np.load(path) as data:
            keys = json.loads(str(data["skills"]))
            self._centroids = {k: data[f"centroids_{i}"] for i, k in enumerate(keys)}
            self._rows = {k: data[f"rows_{i}"] for i, k in enumerate(keys)}


class FakeSkillSampler(_Replay):
    """Replays the actions of the training example nearest to the query, plus seeded noise."""

    what = "action"

    @staticmethod
    def _rows_of(example: SkillExample) -> F:
        return np.array(example.actions, dtype=np.float64)

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        return self._replay(query, num_samples, seed)


class FakeEffectModel(_Replay):
    """Replays the effects of the training example nearest to the query, plus seeded noise."""

    what = "effect"

    @staticmethod
    def _rows_of(example: SkillExample) -> F:
        return np.array(example.effects, dtype=np.float64)

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        return self._replay(query, num_samples, seed)


FAKE_SKILL_SAMPLER = PluginSpec(
    kind=Kind.SKILL_SAMPLER,
    name="fake_skill_sampler",
    factory=FakeSkillSampler,
    config=FakeReplayConfig,
    summary="Test fake: replays the nearest training example's actions with seeded noise.",
)

FAKE_EFFECT_MODEL = PluginSpec(
    kind=Kind.EFFECT_MODEL,
    name="fake_effect_model",
    factory=FakeEffectModel,
    config=FakeReplayConfig,
    summary="Test fake: replays the nearest training example's effects with seeded noise.",
)
