"""Mesh objects: loading with trimesh, convex hulls, and a deterministic approximate convex
decomposition for concave meshes (a bowl, a pot, a basket scanned as one surface).

Convex hulls come from qhull through ``coal`` (Pinocchio's collision library, installed with
``pin``); point sets that qhull cannot hull (flat, collinear, repeated) are refused before they
reach it.

The decomposition needs no external library and gives the same parts on every run:

1. *Voxelize* the mesh at ``pitch = longest side / resolution``: a voxel is solid when its
   centre is inside the mesh (ray parity along z, for a closed mesh) or the mesh surface
   passes through it (so open and thin-walled meshes keep their walls).
2. *Split* recursively: the cell of voxels whose convex hull encloses the largest share of
   empty voxels is cut in two through the middle of its extent along one of nine directions
   (the axes and the diagonals of the coordinate planes, so round walls become wedges),
   the direction whose halves' hulls enclose the fewest empty voxels; until every cell's hull
   encloses fewer than ``CONCAVITY`` x its own voxels, or ``max_parts`` cells exist.
3. *Part* = the convex hull of the mesh surface (densely sampled, spacing ``pitch / 2``) in
   the cell's voxels and their neighbours, plus the corners of the cell's interior voxels:
   the part follows the real surface, not the voxel staircase, and neighbouring parts overlap
   by a voxel instead of leaving cracks.

Accuracy: the parts cover the mesh to within about half a pitch; they bulge past it where a
cell's hull bridges a concavity the splits left, which ``max_parts`` bounds. Measured on a
16 cm bowl with a 5 mm wall (resolution 32, 32 parts): 99 % of the wall is covered and about
10 % of the cavity (sample points inside the rim, above the floor) is filled, along the curve where the
floor turns into the wall. Parametric containers (:mod:`caster_core.containers`) are exact
where a mesh is approximate: prefer them for containers that fit one.
"""

from __future__ import annotations

import functools
import heapq
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError, SpecError

F = NDArray[np.float64]

#: Empty voxels a final cell's hull may enclose, as a fraction of its solid voxels.
CONCAVITY = 0.05


# --- convex hulls -------------------------------------------------------------------------------


class DegenerateHullError(SpecError):
    """Points that span no volume (flat, on a line, or one point) have no 3-D convex hull."""


def _coal_hull(points: F):  # noqa: ANN202 - coal.Convex
    import coal

    if len(points) < 4:
        raise DegenerateHullError(f"{len(points)} distinct points span no volume")
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if singular[0] <= 0 or singular[2] < 1e-5 * singular[0]:  # well clear of what makes qhull abort
        raise DegenerateHullError("the points are flat or on a line: they span no volume")
    vector = coal.StdVec_Vec3s()
    vector.extend(list(np.ascontiguousarray(points, dtype=np.float64)))
    return coal.Convex.convexHull(vector, True, "Qt")


def _unique_rows(points: F) -> F:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(points)):
        raise DegenerateHullError("the points are not all finite")
    scale = max(float(np.abs(points).max(initial=0.0)), 1e-12)
    keys = np.round(points / (scale * 1e-12)).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def hull_vertices(points: F) -> F:
    """The vertices ``(N, 3)`` of the convex hull of ``points`` ``(M, 3)``, in a fixed order."""
    hull = _coal_hull(_unique_rows(points))
    vertices = np.asarray(hull.points(), dtype=np.float64)
    order = np.lexsort(vertices.T[::-1])
    return vertices[order]


def hull_halfspaces(points: F) -> tuple[F, F]:
    """Outward unit normals ``(K, 3)`` and offsets ``(K,)`` of the convex hull of ``points``:
    a point ``p`` is inside when ``normals @ p + offsets <= 0`` for every row."""
    hull = _coal_hull(_unique_rows(points))
    return np.asarray(hull.normals(), dtype=np.float64), np.asarray(hull.offsets(), dtype=np.float64)


def hull_volume(points: F) -> float:
    """Volume (m^3) of the convex hull of ``points``; 0 for points that span no volume."""
    try:
        return float(_coal_hull(_unique_rows(points)).computeVolume())
    except DegenerateHullError:
        return 0.0


def hull_mass_properties(points: F) -> tuple[float, F]:
    """Volume (m^3) and centroid ``(3,)`` of the convex hull of ``points``."""
    hull = _coal_hull(_unique_rows(points))
    return float(hull.computeVolume()), np.asarray(hull.computeCOM(), dtype=np.float64).reshape(3)


def inside_hull(normals: F, offsets: F, points: F, tolerance: float = 1e-9) -> NDArray[np.bool_]:
    """Which of ``points`` ``(N, 3)`` lie in the hull given by :func:`hull_halfspaces`."""
    return np.all(np.asarray(points, float) @ normals.T + offsets <= tolerance, axis=-1)


# --- loading ------------------------------------------------------------------------------------


def load_mesh(path: Path, scale: float = 1.0):  # noqa: ANN201 - trimesh.Trimesh
    """The triangle mesh in ``path``, scaled about its origin; errors are :class:`BadInputError`."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"mesh file not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise BadInputError(f"cannot read mesh {path}: {type(exc).__name__}: {exc}", "give an STL, OBJ, PLY or GLB file") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise BadInputError(f"mesh {path} has no triangles", "give a file with a triangle mesh in it")
    if scale != 1.0:
        mesh = mesh.copy()
        mesh.apply_scale(scale)
    return mesh


def _file_key(path: Path) -> tuple[str, int, int]:
    path = Path(path).resolve()
    if not path.is_file():
        raise MissingFileError(f"mesh file not found: {path}")
    stat = path.stat()
    return str(path), stat.st_mtime_ns, stat.st_size


def mesh_convex_pieces(
    path: Path, scale: float = 1.0, decompose: bool = False, resolution: int = 32, max_parts: int = 32
) -> tuple[F, ...]:
    """Convex pieces of the mesh file, each the hull vertices ``(N, 3)`` in the mesh frame
    (scaled): one piece (the convex hull) without ``decompose``, else :func:`decompose_mesh`.
    Results are cached by file, modification time and settings; arrays are read-only."""
    return _cached_pieces(_file_key(path), float(scale), bool(decompose), int(resolution), int(max_parts))


@functools.lru_cache(maxsize=64)
def _cached_pieces(key: tuple[str, int, int], scale: float, decompose: bool, resolution: int, max_parts: int) -> tuple[F, ...]:
    mesh = load_mesh(Path(key[0]), scale)
    try:
        pieces = decompose_mesh(mesh, resolution, max_parts) if decompose else [hull_vertices(mesh.vertices)]
    except DegenerateHullError as exc:
        raise SpecError(f"mesh {key[0]} is flat: {exc}", "a mesh object needs volume; give it some thickness") from exc
    for piece in pieces:
        piece.setflags(write=False)
    return tuple(pieces)


# --- decomposition ------------------------------------------------------------------------------


def _surface_samples(vertices: F, faces: NDArray[np.int64], spacing: float) -> F:
    """Points on the surface no farther than about ``spacing`` apart: the vertices of the mesh
    subdivided until no edge is longer than ``spacing``, and the faces' centroids."""
    import trimesh

    fine_vertices, fine_faces = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=spacing, max_iter=20)
    return np.vstack([fine_vertices, fine_vertices[fine_faces].mean(axis=1)])


def _inside_by_parity(triangles: F, origin: F, pitch: float, dims: tuple[int, int, int]) -> NDArray[np.bool_]:
    """Solid voxels ``(nx, ny, nz)`` of a closed mesh: a voxel centre is inside when a ray
    from it along +z crosses the surface an odd number of times. The ray columns are shifted
    by a tiny fixed offset so they do not run exactly through edges or vertices."""
    nx, ny, nz = dims
    jitter = np.array([0.1234567, 0.0765432]) * 1e-3 * pitch
    tri = triangles  # (F, 3, 3)
    # Column range each triangle's xy-bounds touch.
    lo = np.floor((tri[:, :, :2].min(axis=1) - origin[:2] - jitter) / pitch - 0.5).astype(int) + 1
    hi = np.floor((tri[:, :, :2].max(axis=1) - origin[:2] - jitter) / pitch - 0.5).astype(int)
    lo = np.clip(lo, 0, [nx - 1, ny - 1])
    hi = np.clip(hi, -1, [nx - 1, ny - 1])
    counts_x = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    counts_y = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    counts = counts_x * counts_y
    solid = np.zeros(dims, dtype=bool)
    if counts.sum() == 0:
        return solid
    owner = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ix = lo[owner, 0] + local % np.maximum(counts_x[owner], 1)
    iy = lo[owner, 1] + local // np.maximum(counts_x[owner], 1)
    px = origin[0] + (ix + 0.5) * pitch + jitter[0]
    py = origin[1] + (iy + 0.5) * pitch + jitter[1]
    a, b, c = tri[owner, 0], tri[owner, 1], tri[owner, 2]
    # Barycentric coordinates of the column point in the triangle's xy projection.
    v0x, v0y = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    v1x, v1y = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    wx, wy = px - a[:, 0], py - a[:, 1]
    det = v0x * v1y - v1x * v0y
    ok = np.abs(det) > 1e-30
    safe = np.where(ok, det, 1.0)
    u = (wx * v1y - v1x * wy) / safe
    v = (v0x * wy - wx * v0y) / safe
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1)
    z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2])
    column = (ix * ny + iy)[hit]
    z = z[hit]
    # One sorted array of (column, z): count the crossings above each voxel centre per column.
    span = nz * pitch + 1.0
    keys = np.sort(column * span + (z - origin[2]))
    centres_z = (np.arange(nz) + 0.5) * pitch
    all_columns = np.arange(nx * ny)
    ends = np.searchsorted(keys, all_columns * span + span - 0.5)
    below = np.searchsorted(keys, (all_columns[:, None] * span + centres_z[None, :]).ravel()).reshape(nx * ny, nz)
    above = ends[:, None] - below
    return (above % 2 == 1).reshape(nx, ny, nz)


def _hull_or_none(points: F) -> tuple[F, F] | None:
    try:
        return hull_halfspaces(points)
    except DegenerateHullError:
        return None


#: Directions of the candidate cutting planes: the axes and the diagonals of the three
#: coordinate planes (so round walls can be cut into 45-degree wedges).
_DIRECTIONS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]], float
) / np.sqrt([[1], [1], [1], [2], [2], [2], [2], [2], [2]])


class _Voxels:
    """The solid voxels of a mesh (indices ``(V, 3)`` into a grid) and the concavity of a set
    of them: how many empty grid cells the convex hull of their centres encloses."""

    def __init__(self, solid: NDArray[np.bool_], origin: F, pitch: float) -> None:
        self.solid = solid
        self.origin = origin
        self.pitch = pitch
        self.index = np.argwhere(solid)
        self.centres = origin + (self.index + 0.5) * pitch

    def empty_in_hull(self, members: NDArray[np.int64]) -> int:
        """Empty grid cells inside the convex hull of the voxels ``members`` (rows of
        :attr:`index`), each voxel taken as a cube of 0.98 pitch (so a thin layer of voxels
        still has a hull, and the empty cells next to a flat face are not inside it)."""
        centres = self.centres[members]
        half = 0.49 * self.pitch
        halfspaces = _hull_or_none(centres)
        if halfspaces is None:  # a flat or linear set: hull the shrunken cubes themselves
            halfspaces = hull_halfspaces((centres[:, None, :] + 2.0 * half * _CORNERS[None]).reshape(-1, 3))
            normals, offsets = halfspaces
        else:  # the hull of the centres grown by the cube: each face moves out by its support
            normals, offsets = halfspaces
            offsets = offsets - half * np.abs(normals).sum(axis=1)
        lo = self.index[members].min(axis=0) - 1
        hi = self.index[members].max(axis=0) + 2
        lo = np.maximum(lo, 0)
        block = self.solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        empty = np.argwhere(~block)
        if len(empty) == 0:
            return 0
        points = self.origin + (empty + lo + 0.5) * self.pitch
        return int(inside_hull(normals, offsets, points, tolerance=1e-9 * self.pitch).sum())


def _best_split(voxels: _Voxels, members: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
    """The two halves of ``members`` whose hulls enclose the fewest empty cells, over the
    planes through the middle of their extent along each of :data:`_DIRECTIONS`; None when
    no plane splits them."""
    best = None
    centres = voxels.centres[members]
    for k, direction in enumerate(_DIRECTIONS):
        height = centres @ direction
        low, high = float(height.min()), float(height.max())
        if high - low < 1.5 * voxels.pitch:
            continue
        below = height < 0.5 * (low + high)
        if below.all() or not below.any():
            continue
        left, right = members[below], members[~below]
        key = (voxels.empty_in_hull(left) + voxels.empty_in_hull(right), k)
        if best is None or key < best[0]:
            best = (key, left, right)
    return None if best is None else (best[1], best[2])


def decompose_mesh(mesh, resolution: int = 32, max_parts: int = 32, concavity: float = CONCAVITY) -> list[F]:  # noqa: ANN001
    """Convex pieces ``[(N_i, 3), ...]`` (hull vertices, mesh frame) whose union approximates
    ``mesh`` (a ``trimesh.Trimesh``, closed or open); deterministic. See the module docstring
    for the method and its accuracy."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    pitch = float((high - low).max()) / resolution
    if pitch <= 0:
        raise DegenerateHullError("the mesh is a single point")
    origin = low - pitch
    dims = tuple(int(d) for d in np.ceil((high - low) / pitch).astype(int) + 2)
    spacing = 0.5 * pitch
    samples = _surface_samples(vertices, faces, spacing)

    solid = _inside_by_parity(vertices[faces], origin, pitch, dims) if mesh.is_watertight else np.zeros(dims, bool)
    sample_cells = np.clip(np.floor((samples - origin) / pitch).astype(int), 0, np.array(dims) - 1)
    solid[sample_cells[:, 0], sample_cells[:, 1], sample_cells[:, 2]] = True
    voxels = _Voxels(solid, origin, pitch)

    everything = np.arange(len(voxels.index))
    heap = [(-voxels.empty_in_hull(everything) / len(everything), 0, everything)]
    final: list[NDArray[np.int64]] = []
    order = 1
    while heap and len(heap) + len(final) < max_parts:
        badness, _, members = heapq.heappop(heap)
        split = _best_split(voxels, members) if -badness > concavity else None
        if split is None:
            final.append(members)
            continue
        for child in split:
            heapq.heappush(heap, (-voxels.empty_in_hull(child) / len(child), order, child))
            order += 1
    final += [members for _, _, members in sorted(heap, key=lambda item: item[1])]

    # Label the grid with the cells, grow each cell by one voxel along the solid (so that
    # neighbouring parts overlap instead of leaving cracks) and hull the surface there.
    label = np.full(dims, -1, dtype=np.int64)
    for k, members in enumerate(final):
        i = voxels.index[members]
        label[i[:, 0], i[:, 1], i[:, 2]] = k
    sample_label = label[sample_cells[:, 0], sample_cells[:, 1], sample_cells[:, 2]]
    interior = _interior(solid)
    pieces = []
    for k, members in enumerate(final):
        own = np.zeros(dims, dtype=bool)
        i = voxels.index[members]
        own[i[:, 0], i[:, 1], i[:, 2]] = True
        grown = _dilate(own) & solid
        near = samples[grown[sample_cells[:, 0], sample_cells[:, 1], sample_cells[:, 2]]]
        inner = np.argwhere(own & interior)
        corners = (origin + (inner + 0.5) * pitch)[:, None, :] + _CORNERS[None] * pitch
        points = np.vstack([near, corners.reshape(-1, 3), samples[sample_label == k]])
        try:
            pieces.append(hull_vertices(points))
        except DegenerateHullError:
            continue  # a sliver of surface that holds no volume: its neighbours cover it
    if not pieces:
        pieces = [hull_vertices(vertices)]
    return pieces


_CORNERS = np.array([[dx, dy, dz] for dx in (-0.5, 0.5) for dy in (-0.5, 0.5) for dz in (-0.5, 0.5)])


def _dilate(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``mask`` grown by one voxel along the six axis directions."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    out[:, :, 1:] |= mask[:, :, :-1]
    out[:, :, :-1] |= mask[:, :, 1:]
    return out


def _interior(solid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Solid voxels whose 26 neighbours are all solid (their corners lie inside the mesh)."""
    padded = np.pad(solid, 1, constant_values=False)
    out = solid.copy()
    nx, ny, nz = solid.shape
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                out &= padded[1 + dx:1 + dx + nx, 1 + dy:1 + dy + ny, 1 + dz:1 + dz + nz]
    return out
