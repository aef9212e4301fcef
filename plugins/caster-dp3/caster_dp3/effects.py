"""The ``dp3_diffusion`` EffectModel: per skill, a residual MLP denoises the ``E x 9`` effect
rows, conditioned on the entities' point cloud and the start row."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.skills import SkillQuery
from caster_dp3.skillset import DiffusionSkills

__all__ = ["DP3EffectModel"]


class DP3EffectModel(DiffusionSkills):
    """``fit``, ``skills``, ``save`` and ``load`` as in :class:`~caster_dp3.skillset.DiffusionSkills`."""

    target = "effects"
    kind = "effect_model"

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> NDArray[np.float64]:
        """``(num_samples, E, 9)`` effect rows (the skill's entities in order) in the anchor frame."""
        return self._draw(query, num_samples, seed)
