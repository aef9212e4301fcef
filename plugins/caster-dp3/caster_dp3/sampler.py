"""The ``dp3_diffusion`` SkillSampler: per skill, a 1-D conditional U-Net denoises the ``H x 10``
action rows, conditioned on the entities' point cloud and the start row."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.skills import SkillQuery
from caster_dp3.skillset import DiffusionSkills

__all__ = ["DP3SkillSampler"]


class DP3SkillSampler(DiffusionSkills):
    """``fit``, ``skills``, ``save`` and ``load`` as in :class:`~caster_dp3.skillset.DiffusionSkills`."""

    target = "actions"
    kind = "skill_sampler"

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> NDArray[np.float64]:
        """``(num_samples, H, 10)`` action rows in the anchor frame; same query and seed, same samples."""
        return self._draw(query, num_samples, seed)
