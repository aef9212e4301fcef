"""Kinematic pouring: where a particle group goes when its container is tilted, without physics.

Trackers follow rigid objects, not 8 mm spheres of water, so a kinematic replay has to say what
the particles do. The rule is deliberately coarse and documented (docs/validators/predicate.md):

1. Every sphere of a group that starts ``inside`` a container rides rigidly with it (its pose
   in the container's frame stays what it was at frame 0).
2. At the first frame at which the container's z axis is tilted more than ``spill_tilt_rad``
   from the world's +z, the whole group leaves through the container's lowest rim point (in
   ``W``) and drops straight down.
3. It lands in the first other container whose cavity holds the point below the lip (at that
   container's floor height plus the sphere radius); from then on it rides with that
   container. With no container below, it rests on the table top at the lip's x, y.

Poses are ``X_WO`` ``(T, M, 7)`` in ``W``; heights in metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core.cavities import CAVITY_TYPES, Cavity, container_cavity
from caster_core.geometry import compose_poses, invert_pose, quat_to_matrix, transform_points
from caster_core.specs import TaskSpec

F = NDArray[np.float64]

__all__ = ["pour_particles", "rim_points"]

RIM_SAMPLES = 32


def rim_points(cavity: Cavity) -> F:
    """Points ``(N, 3)`` on the cavity's rim in the container frame ``O`` (m)."""
    if cavity.round:
        radius = float(cavity.radius_at(np.array([cavity.rim_z]))[0])
        angles = np.linspace(0.0, 2.0 * np.pi, RIM_SAMPLES, endpoint=False)
        return np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full(RIM_SAMPLES, cavity.rim_z)], axis=1)
    rects = np.asarray(cavity.rects, float)
    corners = [(x, y) for x_low, x_high, y_low, y_high in rects for x in (x_low, x_high) for y in (y_low, y_high)]
    return np.array([[x, y, cavity.rim_z] for x, y in corners], float)


def _tilt_rad(quats: F) -> F:
    """Angle (rad) between each frame's z axis and the world's +z, quaternions ``(T, 4)``."""
    return np.arccos(np.clip(quat_to_matrix(quats)[:, 2, 2], -1.0, 1.0))


def pour_particles(task: TaskSpec, object_names: Sequence[str], poses: F, spill_tilt_rad: float) -> F:
    """The poses ``(T, M, 7)`` with every particle group moved by the rule of the module
    docstring; objects that are not particles keep their poses. A group without an ``inside``
    container (one filled into a region) stays where it is."""
    names = list(object_names)
    index = {name: i for i, name in enumerate(names)}
    out = np.array(poses, dtype=np.float64, copy=True)
    scene = task.scene
    containers = [o for o in scene.objects if o.shape.type in CAVITY_TYPES and o.name in index]
    cavities = {o.name: container_cavity(o) for o in containers}
    for group in scene.particles:
        carrier = group.inside
        spheres = [index[name] for name in group.names() if name in index]
        if carrier is None or carrier not in index or not spheres:
            continue
        c = index[carrier]
        X_CP = compose_poses(invert_pose(out[0, c])[None], out[0, spheres])  # (N, 7) spheres in the carrier
        tilted = np.flatnonzero(_tilt_rad(out[:, c, 3:]) > spill_tilt_rad)
        spill = int(tilted[0]) if tilted.size else out.shape[0]
        out[:spill, spheres] = compose_poses(out[:spill, c][:, None], X_CP[None])
        if spill == out.shape[0]:
            continue
        rim_W = transform_points(out[spill, c], rim_points(cavities[carrier]))
        lip = rim_W[int(np.argmin(rim_W[:, 2]))]
        landed = False
        for other in containers:
            if other.name == carrier:
                continue
            o = index[other.name]
            cavity = cavities[other.name]
            floor_W = transform_points(out[spill, o], np.array([[0.0, 0.0, cavity.floor_z]]))[0]
            point_W = np.array([lip[0], lip[1], floor_W[2] + group.radius])
            if cavity.contains(transform_points(invert_pose(out[spill, o]), point_W[None]))[0]:
                X_OP = compose_poses(invert_pose(out[spill, o]), np.array([*point_W, 1.0, 0.0, 0.0, 0.0]))
                out[spill:, spheres] = compose_poses(out[spill:, o], X_OP[None])[:, None]
                landed = True
                break
        if not landed:
            out[spill:, spheres] = np.array([lip[0], lip[1], scene.table.height + group.radius, 1.0, 0.0, 0.0, 0.0])
    return out
