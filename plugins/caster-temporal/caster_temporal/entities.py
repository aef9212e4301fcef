"""Which scene objects a grasp and a release involve, from the scene's shapes and the TCP path.

Objects are the scene's (their *initial* poses and shapes; :func:`caster_core.shapes.object_parts`
lowers each to convex parts), restricted to the names a segmenter was given. Distances are
between surfaces (coal's signed distance through :mod:`caster_core.shapes`; negative inside).
A grasped object is carried rigidly with the TCP, so its pose at the release is
``X_WO(release) = X_WT(release) X_WT(grasp)^-1 X_WO(grasp)``, and from then on that estimate
stands for its pose (a later grasp or place sees it where it was put).

A grasped part on a hinge (a handle on a door) does not travel with the TCP: it turns the
articulation, the first object up its hinge chain whose hinge has a range of its own (more
than ``FIXED_SPAN_RAD``; a handle attached with a few milliradians of play is part of its door).
The turn is the TCP's rotation about that hinge's axis between the grasp and the release, and
from then on the articulation and everything hinged to it stand at the new angle.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import invert_pose, matrix_to_quat, pose_to_matrix, rotvec_from_quat
from caster_core.scene import initial_poses
from caster_core.shapes import GeomPart, PlacedPart, object_parts, place_parts, signed_distance
from caster_core.specs import SceneSpec

__all__ = ["SceneObjects"]

F = NDArray[np.float64]
_POINT = GeomPart("sphere", (1e-4,))

FIXED_SPAN_RAD = 0.05
"""A hinge whose range spans at most this (rad) holds its object to the parent (play, not a joint)."""


class SceneObjects:
    """The given objects of a scene with a current pose estimate each (initially the scene's)."""

    def __init__(self, scene: SceneSpec, names: Iterable[str]) -> None:
        wanted = set(names)
        self._scene = scene
        self._hinges = {o.name: o.attached for o in scene.objects if o.attached is not None}
        self.angles: dict[str, float] = {name: hinge.initial_rad for name, hinge in self._hinges.items()}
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

    def articulation(self, name: str) -> tuple[str, str] | None:
        """``(part, parent)`` of the joint that grasping ``name`` turns: the first object up
        ``name``'s hinge chain whose hinge spans more than ``FIXED_SPAN_RAD``; None when the
        chain has none (a free object)."""
        current = name
        while current in self._hinges:
            hinge = self._hinges[current]
            if hinge.range_rad[1] - hinge.range_rad[0] > FIXED_SPAN_RAD:
                return current, hinge.parent
            current = hinge.parent
        return None

    def turn(self, part: str, tcp_at_grasp: F, tcp_now: F) -> float:
        """The hinge angle change (rad) of ``part`` that turns the TCP from ``tcp_at_grasp`` to
        ``tcp_now`` (both ``(7,)``): their relative rotation about the hinge's axis in ``W``."""
        hinge = self._hinges[part]
        parent = initial_poses(self._scene, self.angles)[hinge.parent]
        axis_W = parent[:3, :3] @ hinge.axis_unit()
        R = pose_to_matrix(tcp_now)[:3, :3] @ pose_to_matrix(tcp_at_grasp)[:3, :3].T
        return float(rotvec_from_quat(matrix_to_quat(R)) @ axis_W)

    def set_angle(self, part: str, angle_rad: float) -> None:
        """Put ``part``'s hinge at ``angle_rad`` (within its range): its pose and those of the
        objects hinged to it follow."""
        low, high = self._hinges[part].range_rad
        self.angles[part] = float(np.clip(angle_rad, low, high))
        poses = initial_poses(self._scene, self.angles)
        for name in self._parts:
            current = name
            while current in self._hinges and current != part:
                current = self._hinges[current].parent
            if current == part:
                self.poses[name] = np.array(poses[name])
