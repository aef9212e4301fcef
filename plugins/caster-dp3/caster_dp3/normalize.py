"""Per-skill min-max normalisation to [-1, 1] (numpy).

Each column (an action dimension, or an entity's effect dimension) is mapped linearly so that
its smallest training value is -1 and its largest +1. A column that barely varies (a gripper
never used, a rotation entry that stays put) gets a half-range of at least ``min_half_range``,
so it maps to about 0 and comes back as its training value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MinMax"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class MinMax:
    """``low`` and ``high`` of the training data, shape of one row (e.g. ``(10,)``, ``(E, 9)``)."""

    low: F
    high: F
    min_half_range: float = 1e-4

    @classmethod
    def of(cls, data: NDArray[np.floating], row_ndim: int, min_half_range: float = 1e-4) -> MinMax:
        """Statistics over every leading axis of ``data``, keeping its last ``row_ndim`` axes."""
        data = np.asarray(data, dtype=np.float64)
        axes = tuple(range(data.ndim - row_ndim))
        return cls(data.min(axis=axes), data.max(axis=axes), min_half_range)

    @property
    def _centre(self) -> F:
        return (self.low + self.high) / 2

    @property
    def _half(self) -> F:
        return np.maximum((self.high - self.low) / 2, self.min_half_range)

    def normalize(self, x: NDArray[np.floating]) -> F:
        return (np.asarray(x, dtype=np.float64) - self._centre) / self._half

    def denormalize(self, y: NDArray[np.floating]) -> F:
        return np.asarray(y, dtype=np.float64) * self._half + self._centre

    def to_state(self) -> dict[str, Any]:
        """Plain lists and numbers (for a file torch loads with ``weights_only``)."""
        return {"low": self.low.tolist(), "high": self.high.tolist(), "min_half_range": self.min_half_range}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> MinMax:
        return cls(np.asarray(state["low"], dtype=np.float64), np.asarray(state["high"], dtype=np.float64), float(state["min_half_range"]))
