"""Farthest point sampling, deterministic (numpy).

The first point is the one farthest from the cloud's centroid; each next one is the point
farthest from those already chosen (ties: the lowest index). So the choice depends on the
points, not on a random start, and the same cloud gives the same selection.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["farthest_point_indices", "resample_indices"]


def farthest_point_indices(points: NDArray[np.floating], count: int) -> NDArray[np.int64]:
    """Indices of ``min(count, N)`` points of ``points (N, 3)``, in the order chosen."""
    points = np.asarray(points, dtype=np.float64)
    n = points.shape[0]
    if n == 0:
        raise ValueError("farthest point sampling needs at least one point")
    count = min(int(count), n)
    columns = np.ascontiguousarray(points.T)
    distance, step = np.empty(n), np.empty(n)

    def squared_distance_to(index: int) -> None:  # into `distance`, without temporaries
        np.subtract(columns[0], columns[0, index], out=distance)
        np.multiply(distance, distance, out=distance)
        for axis in (1, 2):
            np.subtract(columns[axis], columns[axis, index], out=step)
            np.multiply(step, step, out=step)
            np.add(distance, step, out=distance)

    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = int(np.argmax(np.sum((points - points.mean(axis=0)) ** 2, axis=1)))
    squared_distance_to(int(chosen[0]))
    nearest = distance.copy()
    for i in range(1, count):
        chosen[i] = int(np.argmax(nearest))
        squared_distance_to(int(chosen[i]))
        np.minimum(nearest, distance, out=nearest)
    return chosen


def resample_indices(points: NDArray[np.floating], count: int) -> NDArray[np.int64]:
    """Exactly ``count`` indices: farthest point sampling, and for a cloud of fewer than
    ``count`` points every point in that order, repeated cyclically."""
    order = farthest_point_indices(points, count)
    if order.size == count:
        return order
    return order[np.arange(count) % order.size]
