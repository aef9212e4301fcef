"""``stack_dfs``'s ``sample_order: consensus``: the most typical sample first."""

from __future__ import annotations

import numpy as np

from caster_planning.specs import StackDfsConfig
from caster_planning.stack_dfs import consensus_order


def test_the_stray_sample_comes_last_and_ties_keep_their_index():
    actions = np.zeros((4, 3, 10))
    effects = np.zeros((4, 2, 9))
    actions[:, -1, :3] = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.01, 0.0]]
    order = consensus_order(actions, effects)
    assert order[-1] == 2 and order[0] == 0
    effects[1, 0, :3] = [0.0, 0.0, 0.5]  # sample 1's predicted effect strays: it goes behind the others
    assert consensus_order(actions, effects) == [0, 3, 2, 1]
    assert consensus_order(np.zeros((3, 2, 10)), np.zeros((3, 1, 9))) == [0, 1, 2]


def test_the_default_keeps_the_drawn_order():
    assert StackDfsConfig().sample_order == "drawn"
