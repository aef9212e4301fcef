"""Which scene objects a grasp and a release involve, from the scene's shapes and the TCP path.

Objects are the scene's (their *initial* poses and shapes; :func:`caster_core.shapes.object_parts`
lowers each to convex parts), restricted to the names a segmenter was given. Distances are
between surfaces (coal's signed distance through :mod:`caster_core.shapes`; negative inside).
A grasped object is carried rigidly with the TCP, so its pose at the release is
``X_WO(release) = X_WT(release) X_WT(grasp)^-1 X_WO(grasp)``, and from then on that estimate
stands for its pose (a later grasp or place sees it where it was put).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import invert_pose, pose_to_matrix
from caster_core.scene import initial_poses
from caster_core.shapes import GeomPart, PlacedPart, object_parts, place_parts, signed_distance
from caster_core.specs import SceneSpec

__all__ = ["SceneObjects"]

F = NDArray[np.float64]
_POINT = GeomPart("sphere", (1e-4,))


class SceneObjects:
    """The given objects of a scene with a current pose estimate each (initially the scene's)."""

    def __init__(self, scene: SceneSpec, names: Iterable[str]) -> None:
        wanted = set(names)
        poses = initial_poses(scene)
        self.fixed = {o.name: o.fixed for o in scene.objects if o.name in wanted}
        self._parts = {o.name: object_parts(o) for o in scene.objects if o.name in wanted}
        self.poses: dict[str, F] = {name: np.array(poses[name]) for name in self._parts}

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(sorted(self._parts))

    def movable(self) -> tuple[str, ...]:
        return tuple(name for name in self.names if not self.fixed[name])

    def placed(self, name: str, X_WO: F | None = None) -> list[PlacedPart]:
        return place_parts(self._parts[name], self.poses[name] if X_WO is None else X_WO)

    def point_distance(self, name: str, point_W: F) -> float:
        """Distance (m) from ``point_W`` to the surface of ``name`` at its current pose."""
        X = np.eye(4)
        X[:3, 3] = point_W
        point = place_parts([_POINT], X)[0]
        return min(signed_distance(point, part) for part in self.placed(name)) + _POINT.size[0]

    def distance(self, a: list[PlacedPart], name: str) -> float:
        """Surface distance (m) between the placed parts ``a`` and object ``name`` at its current pose."""
        return min(signed_distance(p, q) for p in a for q in self.placed(name))

    def nearest_to_point(self, point_W: F, candidates: Iterable[str]) -> tuple[str, float] | None:
        """The candidate whose surface is nearest ``point_W``, and the distance; None without candidates."""
        found = [(self.point_distance(name, point_W), name) for name in sorted(candidates)]
        return (min(found)[1], min(found)[0]) if found else None

    def nearest_to_object(self, name: str, X_WO: F, candidates: Iterable[str]) -> tuple[str, float] | None:
        """The candidate whose surface is nearest object ``name`` placed at ``X_WO``."""
        held = self.placed(name, X_WO)
        found = [(self.distance(held, other), other) for other in sorted(candidates) if other != name]
        return (min(found)[1], min(found)[0]) if found else None

    def carried(self, name: str, tcp_at_grasp: F, tcp_now: F) -> F:
        """``X_WO`` ``(4, 4)`` of ``name`` carried rigidly by the TCP from pose ``tcp_at_grasp``
        to ``tcp_now`` (both ``(7,)``)."""
        return pose_to_matrix(tcp_now) @ pose_to_matrix(invert_pose(tcp_at_grasp)) @ self.poses[name]
