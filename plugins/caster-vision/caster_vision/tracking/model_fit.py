"""Pose search against the twin's object geometry: render-and-compare with depth and colour.

Sparse flow loses an object that the hand hides or that turns its tracked face away (a cup
tilted to pour, a lid swung past edge-on). The scene still says what the object is, so a pose
hypothesis can be checked against the whole frame: sample the object's surface (its convex
parts, :func:`caster_core.shapes.object_parts`), move the samples by the hypothesis, keep those
facing the camera, project them, and compare each with the frame's aligned depth ``D`` and
an object-colour probability ``p`` at its pixel (camera depth ``z`` of the sample):

* ``|D - z| <= tol``: the surface is where the hypothesis puts it; it counts ``p`` (the hand
  that holds the object is at the same depth, and its colour tells it apart);
* ``D > z + tol`` where ``D`` is the static scene's depth (the observation's, within ``tol``):
  the camera sees the scene *through* the hypothesised surface: counts -1 (a nearer occluder
  drawn over the object, whatever its depth, is not evidence against it);
* ``D < z - tol``: something nearer hides it (the hand, another object, another part of the
  object itself): counts 0.

Samples behind a nearer sample of the same hypothesis (a coarse z-buffer) are left out. The
score of a hypothesis is the sum over the remaining samples inside the image divided by their
number, in [-1, 1]. :func:`search_pose` climbs it from a few starting poses by turning
about the object's centre (``W`` axes) and shifting it, with shrinking steps; hinged parts
search their one angle instead (:func:`search_angle`).

The colour probability comes from frame 0: a hue-saturation-value histogram of the object's
mask against the rest of the image (:class:`ColourModel`). A colour never seen in frame 0 (a
hand that enters later) gets a low probability, so it is not taken for the object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import pose_to_matrix
from caster_core.meshes import hull_halfspaces, inside_hull
from caster_core.shapes import GeomPart, part_contains
from caster_core.types import CameraIntrinsics

__all__ = ["ColourModel", "SurfaceModel", "pose_scores", "search_angle", "search_pose", "surface_model"]

F = NDArray[np.float64]

HUE_BINS, SAT_BINS, VAL_BINS = 30, 8, 4
CELL_PX = 4  # z-buffer cell (px) of the self-occlusion test
SELF_OCCLUSION_M = 0.01  # a sample this far behind the nearest one in its cell is hidden


# --- the object's surface ---------------------------------------------------------------------


@dataclass(frozen=True)
class SurfaceModel:
    """Surface samples of an object in its frame ``O``: points ``(N, 3)`` (m) and outward unit
    normals ``(N, 3)``."""

    points_O: F
    normals_O: F

    def every(self, step: int) -> SurfaceModel:
        """Every ``step``-th sample (a cheaper model for coarse search)."""
        return SurfaceModel(points_O=self.points_O[::step], normals_O=self.normals_O[::step])


def _fibonacci(n: int) -> F:
    """``n`` near-uniform unit vectors ``(n, 3)``."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def _grid(a: float, b: float, spacing: float) -> tuple[F, F]:
    """Cell centres of an ``a`` x ``b`` rectangle centred on 0 at about ``spacing``."""
    na, nb = max(1, math.ceil(a / spacing)), max(1, math.ceil(b / spacing))
    u = (np.arange(na) + 0.5) / na * a - 0.5 * a
    v = (np.arange(nb) + 0.5) / nb * b - 0.5 * b
    U, V = np.meshgrid(u, v, indexing="ij")
    return U.ravel(), V.ravel()


def _box(size: Sequence[float], spacing: float) -> tuple[F, F]:
    half = 0.5 * np.asarray(size, float)
    points, normals = [], []
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        u, v = _grid(2 * half[others[0]], 2 * half[others[1]], spacing)
        for sign in (-1.0, 1.0):
            p = np.zeros((len(u), 3))
            p[:, others[0]], p[:, others[1]], p[:, axis] = u, v, sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            points.append(p)
            normals.append(n)
    return np.concatenate(points), np.concatenate(normals)


def _disc(radius: float, z: float, sign: float, spacing: float) -> tuple[F, F]:
    rings = max(1, math.ceil(radius / spacing))
    points = [np.array([[0.0, 0.0, z]])]
    for k in range(1, rings + 1):
        r = radius * k / rings
        m = max(6, math.ceil(2 * math.pi * r / spacing))
        a = 2 * math.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        points.append(np.stack([r * np.cos(a), r * np.sin(a), np.full(m, z)], 1))
    p = np.concatenate(points)
    return p, np.tile([0.0, 0.0, sign], (len(p), 1))


def _side(radius: float, height: float, spacing: float) -> tuple[F, F]:
    """Samples and normals of the open side wall of a z-axis cylinder centred on 0."""
    m = max(8, math.ceil(2 * math.pi * radius / spacing))
    h = max(1, math.ceil(height / spacing))
    a = 2 * math.pi * np.arange(m) / m
    z = (np.arange(h) + 0.5) / h * height - 0.5 * height
    A, Z = np.meshgrid(a, z, indexing="ij")
    side_n = np.stack([np.cos(A.ravel()), np.sin(A.ravel()), np.zeros(A.size)], 1)
    side = side_n * [radius, radius, 0.0] + np.stack([np.zeros(A.size), np.zeros(A.size), Z.ravel()], 1)
    return side, side_n


def _cylinder(radius: float, height: float, spacing: float) -> tuple[F, F]:
    side, side_n = _side(radius, height, spacing)
    top, top_n = _disc(radius, 0.5 * height, 1.0, spacing)
    bottom, bottom_n = _disc(radius, -0.5 * height, -1.0, spacing)
    return np.concatenate([side, top, bottom]), np.concatenate([side_n, top_n, bottom_n])


def _sphere(radius: float, spacing: float) -> tuple[F, F]:
    n = _fibonacci(max(12, math.ceil(4 * math.pi * radius**2 / spacing**2)))
    return radius * n, n


def _capsule(radius: float, length: float, spacing: float) -> tuple[F, F]:
    side, side_n = _side(radius, length, spacing)
    ball_p, ball_n = _sphere(radius, spacing)
    up = ball_n[:, 2] >= 0
    caps = np.where(up[:, None], ball_p + [0, 0, 0.5 * length], ball_p - [0, 0, 0.5 * length])
    return np.concatenate([side, caps]), np.concatenate([side_n, ball_n])


def _ellipsoid(radii: Sequence[float], spacing: float) -> tuple[F, F]:
    a = np.asarray(radii, float)
    area = 4 * math.pi * ((a[0] * a[1]) ** 1.6 + (a[0] * a[2]) ** 1.6 + (a[1] * a[2]) ** 1.6) ** (1 / 1.6) / 3 ** (1 / 1.6)
    u = _fibonacci(max(12, math.ceil(area / spacing**2)))
    n = u / a
    return u * a, n / np.linalg.norm(n, axis=1, keepdims=True)


def _triangle(a: F, b: F, c: F, spacing: float) -> F:
    """Points about ``spacing`` apart inside triangle ``abc`` (barycentric grid)."""
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
    k = max(1, math.ceil(math.sqrt(2.0 * area) / spacing))
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    keep = (i + j) <= k - 1
    s, t = (i[keep] + 1 / 3) / k, (j[keep] + 1 / 3) / k
    return a + s[:, None] * (b - a) + t[:, None] * (c - a)


def _hull(vertices: F, normals: F, offsets: F, spacing: float) -> tuple[F, F]:
    """Samples on each face of the convex hull of ``vertices`` (planes from
    :func:`caster_core.meshes.hull_halfspaces`): the face's vertices ordered around their
    centre, fanned into triangles."""
    scale = float(np.ptp(vertices, axis=0).max()) or 1.0
    points, out_normals = [], []
    for n, o in zip(normals, offsets):
        face = vertices[np.abs(vertices @ n + o) <= 1e-6 * scale + 1e-9]
        if len(face) < 3:
            continue
        centre = face.mean(axis=0)
        e1 = face[0] - centre
        e1 = e1 / (np.linalg.norm(e1) or 1.0)
        e2 = np.cross(n, e1)
        order = np.argsort(np.arctan2((face - centre) @ e2, (face - centre) @ e1))
        ring = face[order]
        for k in range(len(ring)):
            p = _triangle(centre, ring[k], ring[(k + 1) % len(ring)], spacing)
            points.append(p)
            out_normals.append(np.tile(n, (len(p), 1)))
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(points), np.concatenate(out_normals)


def _part_samples(part: GeomPart, spacing: float, halfspaces: tuple[F, F] | None) -> tuple[F, F]:
    s = part.size
    if part.kind == "box":
        return _box(s, spacing)
    if part.kind == "cylinder":
        return _cylinder(s[0], s[1], spacing)
    if part.kind == "capsule":
        return _capsule(s[0], s[1], spacing)
    if part.kind == "sphere":
        return _sphere(s[0], spacing)
    if part.kind == "ellipsoid":
        return _ellipsoid(s, spacing)
    assert halfspaces is not None
    return _hull(np.asarray(part.vertices, float), *halfspaces, spacing)


def _radius(part: GeomPart, X_OP: F) -> float:
    """A bound on the distance of ``part``'s points from its origin (m)."""
    if part.kind == "mesh":
        return float(np.max(np.linalg.norm(np.asarray(part.vertices, float), axis=1)))
    if part.kind == "box":
        return 0.5 * float(np.linalg.norm(part.size))
    if part.kind in ("cylinder", "capsule"):
        return float(part.size[0] + 0.5 * part.size[1] + (part.size[0] if part.kind == "capsule" else 0.0))
    return float(max(part.size))


def surface_model(parts: Sequence[GeomPart], spacing_m: float, max_points: int) -> SurfaceModel:
    """Samples about ``spacing_m`` apart on the outer surface of an object made of convex
    ``parts`` (faces shared with another part are dropped), thinned evenly to ``max_points``."""
    halfspaces = [hull_halfspaces(np.asarray(p.vertices, float)) if p.kind == "mesh" else None for p in parts]
    frames = [pose_to_matrix(np.asarray(p.X_OP, float)) for p in parts]

    def inside(index: int, p_O: F) -> NDArray[np.bool_]:
        part = parts[index]
        if part.kind != "mesh":
            return part_contains(part, p_O)
        X = frames[index]
        return inside_hull(*halfspaces[index], (p_O - X[:3, 3]) @ X[:3, :3])

    centres = np.array([X[:3, 3] for X in frames])
    points, normals = [], []
    for index, part in enumerate(parts):
        p, n = _part_samples(part, spacing_m, halfspaces[index])
        p = p @ frames[index][:3, :3].T + frames[index][:3, 3]
        n = n @ frames[index][:3, :3].T
        reach = float(np.max(np.linalg.norm(p - centres[index], axis=1))) if len(p) else 0.0
        inner = np.zeros(len(p), bool)
        for other in range(len(parts)):
            if other != index and np.linalg.norm(centres[other] - centres[index]) <= reach + _radius(parts[other], frames[other]):
                inner |= inside(other, p + 1e-4 * n)  # just outside this face is inside another part: an inner face
        points.append(p[~inner])
        normals.append(n[~inner])
    P, N = np.concatenate(points), np.concatenate(normals)
    if len(P) > max_points:
        pick = np.linspace(0, len(P) - 1, max_points).round().astype(int)
        P, N = P[pick], N[pick]
    return SurfaceModel(points_O=P, normals_O=N)


# --- colour -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ColourModel:
    """Probability that a pixel shows the object, by its HSV bin: ``table`` ``(HUE_BINS,
    SAT_BINS, VAL_BINS)`` from frame 0's object pixels against the other pixels."""

    table: NDArray[np.float32]

    @staticmethod
    def _bins(rgb: NDArray[np.uint8]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
        h = (hsv[..., 0].astype(np.intp) * HUE_BINS) // 180
        s = (hsv[..., 1].astype(np.intp) * SAT_BINS) // 256
        v = (hsv[..., 2].astype(np.intp) * VAL_BINS) // 256
        return h, s, v

    @classmethod
    def fit(cls, rgb: NDArray[np.uint8], mask: NDArray[np.bool_], floor: float = 2e-3) -> ColourModel:
        """From frame 0 ``rgb`` ``(H, W, 3)`` and the object's mask ``(H, W)``. Both
        histograms are normalised and blurred over neighbouring bins (shading changes as
        the object turns); ``floor`` is the background share a colour never seen gets."""
        h, s, v = cls._bins(rgb)
        shape = (HUE_BINS, SAT_BINS, VAL_BINS)

        def histogram(select: NDArray[np.bool_]) -> F:
            out = np.zeros(shape)
            np.add.at(out, (h[select], s[select], v[select]), 1.0)
            out = out / max(out.sum(), 1.0)
            blurred = out.copy()
            for axis, wrap in ((0, True), (1, False), (2, False)):
                up, down = np.roll(blurred, 1, axis), np.roll(blurred, -1, axis)
                if not wrap:
                    index = [slice(None)] * 3
                    index[axis] = 0
                    up[tuple(index)] = 0
                    index[axis] = -1
                    down[tuple(index)] = 0
                blurred = 0.5 * blurred + 0.25 * (up + down)
            return blurred

        obj, rest = histogram(mask), histogram(~mask)
        return cls(table=(obj / (obj + rest + floor)).astype(np.float32))

    def probability(self, rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Per-pixel object probability ``(H, W)`` of a frame ``(H, W, 3)``."""
        h, s, v = self._bins(rgb)
        return self.table[h, s, v]


# --- scoring and search ---------------------------------------------------------------------------


def pose_scores(X_WO: F, model: SurfaceModel, depth: NDArray[np.float32], probability: NDArray[np.float32],
                static_depth: NDArray[np.float32], intrinsics: CameraIntrinsics, X_WC: F, tolerance_m: float) -> F:
    """Render-and-compare score in [-1, 1] of each pose ``X_WO`` ``(K, 4, 4)`` against a
    frame's aligned depth ``(H, W)`` (m, 0 = unknown), its object probability ``(H, W)`` and
    the static scene's depth ``(H, W)`` (m; see the module docstring); ``-1`` for a pose with
    no camera-facing sample in the image."""
    R, t = X_WO[:, :3, :3], X_WO[:, :3, 3]
    p = np.einsum("kij,nj->kni", R, model.points_O) + t[:, None, :]
    n = np.einsum("kij,nj->kni", R, model.normals_O)
    facing = np.einsum("kni,kni->kn", n, X_WC[:3, 3] - p) > 0
    pc = (p - X_WC[:3, 3]) @ X_WC[:3, :3]
    z = pc[..., 2]
    zs = np.where(z > 1e-6, z, np.nan)
    u = np.rint(intrinsics.fx * pc[..., 0] / zs + intrinsics.cx)
    v = np.rint(intrinsics.fy * pc[..., 1] / zs + intrinsics.cy)
    H, W = depth.shape
    inside = facing & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    ui = np.where(inside, u, 0).astype(np.intp)
    vi = np.where(inside, v, 0).astype(np.intp)
    # the object's own nearer surface hides a sample (the far wall of a cup): a coarse z-buffer
    cells = (H + CELL_PX - 1) // CELL_PX * ((W + CELL_PX - 1) // CELL_PX)
    cell = np.arange(len(X_WO))[:, None] * cells + (vi // CELL_PX) * ((W + CELL_PX - 1) // CELL_PX) + ui // CELL_PX
    nearest = np.full(len(X_WO) * cells, np.inf)
    np.minimum.at(nearest, cell[inside], z[inside])
    inside &= z <= nearest[cell] + SELF_OCCLUSION_M
    D = depth[vi, ui].astype(float)
    known = inside & (D > 0)
    agree = known & (np.abs(D - z) <= tolerance_m)
    through = known & (D > z + tolerance_m) & (np.abs(D - static_depth[vi, ui]) <= tolerance_m)
    value = np.where(agree, probability[vi, ui], 0.0) - through
    count = inside.sum(axis=1)
    return np.where(count > 0, value.sum(axis=1) / np.maximum(count, 1), -1.0)


def _turn(X: F, rotvec: F, shift: F) -> F:
    """``X`` turned by ``rotvec`` (``W`` axes) about its own origin, then shifted (m)."""
    out = X.copy()
    R = cv2.Rodrigues(np.asarray(rotvec, float).reshape(3, 1))[0]
    out[:3, :3] = R @ X[:3, :3]
    out[:3, 3] = X[:3, 3] + shift
    return out


Score = Callable[[F], F]


def _climb(X: F, value: float, score: Score, rotation_steps_rad: Sequence[float], translation_steps_m: Sequence[float],
           moves_per_step: int) -> tuple[F, float]:
    eye = np.eye(3)
    for angle, shift in zip(rotation_steps_rad, translation_steps_m):
        for _ in range(moves_per_step):
            candidates = [_turn(X, sign * angle * eye[a], np.zeros(3)) for a in range(3) for sign in (-1, 1)]
            candidates += [_turn(X, np.zeros(3), sign * shift * eye[a]) for a in range(3) for sign in (-1, 1)]
            values = score(np.stack(candidates))
            k = int(np.argmax(values))
            if values[k] <= value + 1e-9:
                break
            X, value = candidates[k], float(values[k])
    return X, value


def search_pose(starts: Sequence[F], score: Score, rotation_steps_rad: Sequence[float],
                translation_steps_m: Sequence[float], moves_per_step: int = 3, climbs: int = 3,
                coarse_score: Score | None = None) -> tuple[F, float]:
    """Hill-climb ``score`` (poses ``(K, 4, 4)`` -> ``(K,)``) from the ``climbs`` best of
    ``starts`` (``4 x 4`` each): at each step size in turn, try turning about each ``W`` axis
    and shifting along it both ways, and move to the best while it improves (at most
    ``moves_per_step`` moves per size). ``coarse_score`` (a cheaper score, e.g. on fewer
    samples) ranks the starts and runs the climbs; the winner is polished with ``score`` at
    the two finest sizes. Returns the pose and its ``score``."""
    rough = coarse_score or score
    stack = np.stack(starts)
    values = rough(stack)
    climbed = [_climb(stack[k], float(values[k]), rough, rotation_steps_rad, translation_steps_m, moves_per_step)
               for k in np.argsort(-values, kind="stable")[:climbs]]
    X = max(climbed, key=lambda item: item[1])[0]
    value = float(score(X[None])[0])
    return _climb(X, value, score, rotation_steps_rad[-2:], translation_steps_m[-2:], moves_per_step)


def search_angle(starts: Sequence[float], pose_at: Callable[[float], F], score: Score, low: float, high: float,
                 steps_rad: Sequence[float], moves_per_step: int = 4) -> tuple[float, float]:
    """The same climb over one hinge angle in ``[low, high]`` (rad); ``pose_at(angle)`` is the
    part's ``X_WO``. Returns the angle and its score."""
    angles = [float(np.clip(a, low, high)) for a in starts]
    values = score(np.stack([pose_at(a) for a in angles]))
    best = int(np.argmax(values))
    angle, value = angles[best], float(values[best])
    for step in steps_rad:
        for _ in range(moves_per_step):
            tries = [float(np.clip(angle + sign * step, low, high)) for sign in (-1, 1)]
            values = score(np.stack([pose_at(a) for a in tries]))
            k = int(np.argmax(values))
            if values[k] <= value + 1e-9:
                break
            angle, value = tries[k], float(values[k])
    return angle, value
