"""Collision checking of an arm against a scene's points and the table, by spheres.

:class:`RobotSpheres` covers each arm link, the hand and the (open) fingers with a few spheres,
built once per robot from the URDF's collision geometry: Pinocchio loads it and places every
collision object in its arm joint's frame (the fingers, locked at ``finger_open_m``, ride on
the last joint), its triangles (meshes, boxes) are sampled area-uniformly, and each link's
samples are cut into slices along their principal axis, one sphere per slice (centre the
slice's bounding-box centre, radius the farthest sample; the Panda gets 31 spheres). The base link (``link0``) gets none: it stands on the table. Spheres are
conservative (they cover more than the link) and there is no self-collision test.

:class:`CollisionWorld` is what a transit planner stays clear of: obstacle points ``(P, 3)`` in
``W`` (a scene's point cloud, object surfaces), the table's top plane ``z = table_z`` and a
clearance ``margin_m`` (negative: how far a sphere may sink in). A configuration collides when a
sphere's surface comes closer than the margin to a point or to the table plane. The world
builds, once, a distance grid (1 cm cells)
of its points within the arm's reach; a sphere whose grid distance is clearly above or below
its reach is decided from the grid alone, and only those in the band of the grid's error
(a cell diagonal) are measured against every point, so the answer is exact.

Cost: see :meth:`CollisionWorld.in_collision` (``benchmarks/transit_speed.py``; figures in
docs/interfaces/transit_planner.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from caster_core.errors import BadInputError

__all__ = ["CollisionWorld", "RobotSpheres", "robot_spheres", "segment_states"]

F = NDArray[np.float64]

_SAMPLES_PER_M2 = 40_000
"""Surface samples per square metre of collision geometry (about one every 5 mm)."""

_SLICE_M = 0.08
"""Longest slice of a link along its principal axis, one sphere per slice (m)."""

_MAX_SLICES = 6
"""Most spheres per link."""

_CELL_M = 0.01
"""Cell size of a world's distance grid (m), unless the points spread too far for
:data:`_MAX_CELLS`."""

_MAX_CELLS = 2_000_000
"""Most cells of a world's distance grid: a larger point cloud gets coarser cells."""

_CHUNK = 1 << 20
"""Most sphere-point distances computed at once by the exact test."""


@dataclass(frozen=True, eq=False)
class RobotSpheres:
    """``K`` collision spheres of a robot's arm: sphere ``k`` sits at ``centres_J[k]`` ``(3,)``
    in the frame of arm joint ``joint[k]`` (0-based, as :meth:`RobotKinematics.joint_frames
    <caster_core.kinematics.RobotKinematics.joint_frames>` orders them) with radius
    ``radii[k]`` (m) and covers part of the link ``links[k]``; no sphere reaches farther than
    ``reach_m`` from the base frame's origin, whatever the joints. Get one with
    :func:`robot_spheres`."""

    robot: str
    joint: NDArray[np.int64]
    centres_J: F
    radii: F
    links: tuple[str, ...]
    kinematics: object = field(repr=False)
    reach_m: float = 0.0

    @property
    def count(self) -> int:
        """``K``, the number of spheres."""
        return len(self.radii)

    def centres_B(self, q: ArrayLike) -> F:
        """Sphere centres ``(N, K, 3)`` in the base frame B for joint positions ``q`` ``(N, J)`` rad."""
        frames = self.kinematics.joint_frames(q)  # type: ignore[attr-defined]
        if frames.ndim != 4:
            raise BadInputError(f"q must be (N, J) rad, got shape {np.shape(q)}", "one configuration per row")
        X = frames[:, self.joint]  # (N, K, 4, 4)
        return (X[..., :3, :3] @ self.centres_J[:, :, None])[..., 0] + X[..., :3, 3]

    def centres_W(self, q: ArrayLike, X_WB: ArrayLike) -> F:
        """Sphere centres ``(N, K, 3)`` in W for joint positions ``q`` ``(N, J)`` rad and the
        robot base pose ``X_WB`` (4x4)."""
        X_WB = np.asarray(X_WB, dtype=np.float64)
        return self.centres_B(q) @ X_WB[:3, :3].T + X_WB[:3, 3]


_BOX_TRIANGLES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                           [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
"""The 12 triangles of a box whose corner ``i`` has the signs of the bits of ``i`` (x, y, z)."""


def _surface_samples(obj: object, rng: np.random.Generator) -> F:
    """Points ``(S, 3)`` on one Pinocchio collision object's surface (its vertices and
    area-uniform samples), in its joint's frame."""
    geometry = obj.geometry  # type: ignore[attr-defined]
    kind = type(geometry).__name__
    if kind == "Box":
        signs = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)], dtype=np.float64) * 2.0 - 1.0
        vertices, triangles = signs * np.asarray(geometry.halfSide), _BOX_TRIANGLES
    elif kind.startswith("BVHModel"):
        vertices = np.asarray(geometry.vertices(), dtype=np.float64)
        triangles = np.array([[t[0], t[1], t[2]] for t in map(geometry.tri_indices, range(geometry.num_tris))], dtype=np.int64)
    else:
        raise BadInputError(f"collision geometry {obj.name} of type {kind} is not supported",  # type: ignore[attr-defined]
                            "give the URDF's collision elements as meshes or boxes")
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    count = max(64, int(area.sum() * _SAMPLES_PER_M2))
    pick = rng.choice(len(area), size=count, p=area / area.sum())
    u, v = rng.random((2, count, 1))
    flip = (u + v) > 1.0
    u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
    samples = a[pick] + u * (b[pick] - a[pick]) + v * (c[pick] - a[pick])
    local = np.concatenate([vertices, samples])
    placement = np.array(obj.placement.homogeneous)  # type: ignore[attr-defined]
    return local @ placement[:3, :3].T + placement[:3, 3]


def _cover(points: F) -> tuple[F, F]:
    """Spheres (centres ``(S, 3)``, radii ``(S,)``) covering ``points`` ``(n, 3)``: slices of
    at most :data:`_SLICE_M` along the points' principal axis, one sphere each."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    along = (points - mean) @ vt[0]
    length = float(along.max() - along.min())
    slices = int(np.clip(np.ceil(length / _SLICE_M), 1, _MAX_SLICES))
    edges = np.linspace(along.min(), along.max(), slices + 1)
    member = np.clip(np.searchsorted(edges, along, side="right") - 1, 0, slices - 1)
    centres, radii = [], []
    for s in range(slices):
        group = points[member == s]
        if len(group) == 0:
            continue
        centre = 0.5 * (group.min(axis=0) + group.max(axis=0))
        centres.append(centre)
        radii.append(float(np.sqrt(np.max(np.sum((group - centre) ** 2, axis=1)))))
    return np.array(centres), np.array(radii)


@cache
def robot_spheres(robot: str) -> RobotSpheres:
    """The collision spheres of the robot called ``robot`` (built once per process, then cached)."""
    import pinocchio as pin

    from caster_core.kinematics import RobotKinematics
    from caster_core.robots import robot_description

    description = robot_description(robot)
    kinematics = RobotKinematics.load(description)
    full = pin.buildModelFromUrdf(str(description.urdf_path))
    geom_full = pin.buildGeomFromUrdf(full, str(description.urdf_path), pin.GeometryType.COLLISION,
                                      package_dirs=[str(description.package_dir)])
    names = [full.names[i] for i in range(1, full.njoints)]
    lock = [full.getJointId(name) for name in names if name not in description.arm_joints]
    q0 = pin.neutral(full)
    for name in description.finger_joints:
        q0[full.joints[full.getJointId(name)].idx_q] = description.finger_open_m
    _, geom = pin.buildReducedModel(full, geom_full, lock, q0)
    # Group the collision objects by link (Pinocchio names them <link>_<index>).
    groups: dict[str, tuple[int, list[F]]] = {}
    rng = np.random.default_rng(0)
    for obj in geom.geometryObjects:
        if obj.parentJoint == 0:  # the base link stands on the table
            continue
        link = obj.name.rsplit("_", 1)[0]
        joint = int(obj.parentJoint) - 1
        points = _surface_samples(obj, rng)
        if link in groups and groups[link][0] != joint:
            raise BadInputError(f"robot '{robot}': link {link} has geometry on two joints", "name collision objects per link")
        groups.setdefault(link, (joint, []))[1].append(points)
    joints, centres, radii, links = [], [], [], []
    for link, (joint, parts) in groups.items():
        c, r = _cover(np.concatenate(parts))
        joints += [joint] * len(r)
        centres.append(c)
        radii.append(r)
        links += [link] * len(r)
    joint_arr = np.array(joints, dtype=np.int64)
    centre_arr, radius_arr = np.concatenate(centres), np.concatenate(radii)
    for array in (joint_arr, centre_arr, radius_arr):
        array.setflags(write=False)
    # Joint j's origin lies at most the summed distances between the joint origins up to it
    # from B's origin (each distance the same in every configuration).
    origins = kinematics.joint_frames(np.zeros((1, kinematics.num_joints)))[0, :, :3, 3]
    lever = np.cumsum(np.linalg.norm(np.diff(np.concatenate([np.zeros((1, 3)), origins]), axis=0), axis=1))
    reach = float(np.max(lever[joint_arr] + np.linalg.norm(centre_arr, axis=1) + radius_arr))
    return RobotSpheres(robot, joint_arr, centre_arr, radius_arr, tuple(links), kinematics, reach)


@dataclass(frozen=True, eq=False)
class _Grid:
    """A world's distance grid: ``distance`` ``(X, Y, Z)`` float32 holds, for each cell of
    side ``cell_m`` (the first cell's corner at ``origin`` in W), the distance from its centre
    to the nearest centre of a cell holding one of ``points`` (the world's points within the
    arm's reach), exact up to the largest sphere's reach plus ``error_m`` and larger beyond.
    The distance from a sphere centre to the nearest point is within ``error_m`` (a cell
    diagonal: the centre and the point each up to half of one from their cells' centres, plus
    a micrometre for rounding) of its cell's value.

    Built by a separable squared distance transform whose search window per axis is cut at
    that range (3 axes x 2 x window shifted minima over the grid): a site within the range lies
    within the window on every axis, so the cut changes no value inside it.
    """

    origin: F
    cell_m: float
    error_m: float
    distance: NDArray[np.float32]
    points: F


@dataclass(frozen=True, eq=False)
class CollisionWorld:
    """What the arm of ``robot`` (based at ``X_WB``, 4x4) must keep ``margin_m`` away from:
    the points ``points_W`` ``(P, 3)`` (m, in W; ``(0, 3)`` for none) and the table top, the
    plane ``z = table_z`` in W (the arm stays above it; None: no table). A negative ``margin_m`` lets each
    sphere sink that far into the points and below the plane (for points whose place is only
    predicted, off by about that much; the spheres are 1-2 cm larger than the links); it must
    stay above minus the smallest sphere's radius."""

    robot: str
    X_WB: F
    points_W: F
    table_z: float | None
    margin_m: float = 0.01
    _grid: _Grid | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        X_WB = np.array(self.X_WB, dtype=np.float64)
        points = np.array(self.points_W, dtype=np.float64)
        if X_WB.shape != (4, 4) or not np.all(np.isfinite(X_WB)):
            raise BadInputError(f"X_WB must be a finite 4x4 pose, got shape {X_WB.shape}", "the robot base in W")
        if points.size == 0:
            points = np.zeros((0, 3))
        if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
            raise BadInputError(f"points_W must be finite (P, 3) m, got shape {points.shape}", "obstacle points in W; (0, 3) for none")
        if not ((self.table_z is None or np.isfinite(self.table_z)) and np.isfinite(self.margin_m)):
            raise BadInputError(f"table_z {self.table_z} and margin_m {self.margin_m} must be finite", "metres")
        for array in (X_WB, points):
            array.setflags(write=False)
        object.__setattr__(self, "X_WB", X_WB)
        object.__setattr__(self, "points_W", points)
        object.__setattr__(self, "table_z", None if self.table_z is None else float(self.table_z))
        object.__setattr__(self, "margin_m", float(self.margin_m))
        smallest = float(np.min(robot_spheres(self.robot).radii))  # an unknown robot is an error here, not at the first check
        if not self.margin_m > -smallest:
            raise BadInputError(f"margin_m {self.margin_m} must be above minus the smallest sphere's radius ({-smallest:.4f} m)",
                                "a clearance in metres; negative lets the spheres sink that far into the points")
        object.__setattr__(self, "_grid", self._distance_grid())

    @property
    def spheres(self) -> RobotSpheres:
        return robot_spheres(self.robot)

    def _distance_grid(self) -> _Grid | None:
        """The distance grid of the points within the arm's reach (see :class:`_Grid`);
        None without any."""
        spheres = self.spheres
        reach = float(np.max(spheres.radii)) + self.margin_m
        near = np.linalg.norm(self.points_W - self.X_WB[:3, 3], axis=1) <= spheres.reach_m + self.margin_m
        points = self.points_W[near]
        if len(points) == 0:
            return None
        cell = _CELL_M
        while True:
            quantization = float(np.sqrt(3.0) * cell) + 1e-6
            window = int(np.ceil((reach + quantization) / cell)) + 1
            pad = window + 1
            extent = np.ptp(points, axis=0) + 2 * pad * cell
            if np.prod(extent / cell + 1) <= _MAX_CELLS:
                break
            cell *= 1.05 * float(np.cbrt(np.prod(extent / cell + 1) / _MAX_CELLS))
        origin = points.min(axis=0) - pad * cell
        index = np.floor((points - origin) / cell).astype(np.int64)
        shape = tuple(int(n) for n in index.max(axis=0) + pad + 1)
        far = np.float32((window + 1) ** 2)
        squared = np.full(shape, far, dtype=np.float32)
        squared[index[:, 0], index[:, 1], index[:, 2]] = 0.0
        for axis in range(3):
            source = np.moveaxis(squared, axis, 0)
            out = source.copy()
            for k in range(1, window + 1):
                np.minimum(out[k:], source[:-k] + np.float32(k * k), out=out[k:])
                np.minimum(out[:-k], source[k:] + np.float32(k * k), out=out[:-k])
            squared = np.moveaxis(np.minimum(out, far), 0, axis)
        distance = (np.sqrt(squared) * np.float32(cell)).astype(np.float32)
        return _Grid(origin, cell, quantization, distance, points)

    def _check_q(self, q: ArrayLike) -> F:
        q = np.asarray(q, dtype=np.float64)
        J = self.spheres.kinematics.num_joints  # type: ignore[attr-defined]
        if q.ndim != 2 or q.shape[1] != J or not np.all(np.isfinite(q)):
            raise BadInputError(f"q must be finite (N, {J}) rad, got shape {q.shape}", "one configuration per row")
        return q

    def in_collision(self, q: ArrayLike) -> NDArray[np.bool_]:
        """``(N,)`` bool: for each configuration of ``q`` ``(N, J)`` rad, whether a sphere
        comes within ``margin_m`` of a point or of the table plane.

        Cost per configuration (Panda, 31 spheres; ``benchmarks/transit_speed.py`` on a 2-core
        AMD EPYC, a 1,490-point box, random configurations): about 4-7 us each in batches of
        256 and about 80-120 us for one at a time (numpy's per-call overhead), so check
        states in batches where you can (:meth:`segments_free` does).
        """
        q = self._check_q(q)
        spheres = self.spheres
        centres = spheres.centres_W(q, self.X_WB)  # (N, K, 3)
        reach = spheres.radii + self.margin_m
        hit = np.zeros(len(q), bool) if self.table_z is None else np.any(centres[..., 2] - reach < self.table_z, axis=1)
        if self._grid is None:
            return hit
        grid = self._grid
        index = np.floor((centres - grid.origin) / grid.cell_m).astype(np.int64)
        inside = np.all((index >= 0) & (index < grid.distance.shape), axis=-1) & ~hit[:, None]
        rows, cols = np.nonzero(inside)
        # The grid's distance is within grid.error_m of the true one: decide the clear cases
        # from it, measure only the spheres in the band around their reach.
        d = grid.distance[index[rows, cols, 0], index[rows, cols, 1], index[rows, cols, 2]]
        sure = d + grid.error_m < reach[cols]
        hit = hit.copy()
        hit[rows[sure]] = True
        band = (d - grid.error_m < reach[cols]) & ~sure & ~hit[rows]
        rows, cols = rows[band], cols[band]
        if rows.size == 0:
            return hit
        c = centres[rows, cols]  # (n, 3) spheres to measure exactly
        r2 = reach[cols] ** 2
        points = grid.points
        p2 = np.einsum("ij,ij->i", points, points)
        touching = np.zeros(rows.size, dtype=bool)
        step = max(1, _CHUNK // max(1, len(points)))
        for start in range(0, rows.size, step):
            cc = c[start:start + step]
            d2 = np.einsum("ij,ij->i", cc, cc)[:, None] - 2.0 * (cc @ points.T) + p2
            touching[start:start + step] = np.any(d2 < r2[start:start + step, None], axis=1)
        hit[rows[touching]] = True
        return hit

    def segments_free(self, q_a: ArrayLike, q_b: ArrayLike, max_step_rad: float = 0.05) -> NDArray[np.bool_]:
        """``(S,)`` bool: whether each joint-linear segment from ``q_a[s]`` to ``q_b[s]``
        ``(S, J)`` rad is free at the states :func:`segment_states` lists, all checked as one
        batch."""
        q_a, q_b = self._check_q(q_a), self._check_q(q_b)
        states, owner = segment_states(q_a, q_b, max_step_rad)
        hit = np.zeros(len(states), dtype=bool)
        for start in range(0, len(states), _BATCH):
            hit[start:start + _BATCH] = self.in_collision(states[start:start + _BATCH])
        return ~np.bincount(owner, weights=hit, minlength=len(q_a)).astype(bool)

    def path_free(self, q: ArrayLike, max_step_rad: float = 0.05) -> bool:
        """Whether the joint-linear path through the rows of ``q`` ``(N, J)`` rad is free:
        every row and, on each segment between consecutive rows, equally spaced states no more
        than ``max_step_rad`` apart in any joint (:func:`segment_states`)."""
        q = self._check_q(q)
        if len(q) == 1:
            return not bool(self.in_collision(q)[0])
        return bool(np.all(self.segments_free(q[:-1], q[1:], max_step_rad)))


_BATCH = 256
"""Configurations per :meth:`CollisionWorld.in_collision` call of the segment checks."""


def segment_states(q_a: ArrayLike, q_b: ArrayLike, max_step_rad: float = 0.05) -> tuple[F, NDArray[np.int64]]:
    """The states checked on joint-linear segments from ``q_a[s]`` to ``q_b[s]`` ``(S, J)``:
    segment ``s`` is cut into ``n_s = max(1, ceil(max_j |q_b[s, j] - q_a[s, j]| / max_step_rad))``
    equal steps and contributes the ``n_s + 1`` states ``q_a[s] + (k / n_s) (q_b[s] - q_a[s])``,
    ``k = 0..n_s`` (both ends included). Returns the states ``(M, J)`` and each one's segment
    ``(M,)``. A planner that checks these states for its segments checks exactly what
    :meth:`CollisionWorld.path_free` checks for its path."""
    q_a, q_b = np.asarray(q_a, dtype=np.float64), np.asarray(q_b, dtype=np.float64)
    if q_a.shape != q_b.shape or q_a.ndim != 2:
        raise BadInputError(f"segment ends must be two (S, J) arrays, got {q_a.shape} and {q_b.shape}", "one segment per row")
    if not max_step_rad > 0:
        raise BadInputError(f"max_step_rad must be > 0, got {max_step_rad}", "rad per checked step")
    delta = q_b - q_a
    steps = np.maximum(1, np.ceil(np.max(np.abs(delta), axis=1, initial=0.0) / max_step_rad).astype(np.int64))
    owner = np.repeat(np.arange(len(q_a)), steps + 1)
    k = np.arange(int(np.sum(steps + 1))) - np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
    fraction = (k / steps[owner])[:, None]
    states = q_a[owner] + fraction * delta[owner]
    states[k == steps[owner]] = q_b  # the far end exactly, not q_a + 1.0 * delta
    return states, owner
