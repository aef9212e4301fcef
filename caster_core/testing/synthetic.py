"""Synthetic inputs with known answers, generated in code, for contract checks, fakes and tests.

Pictures are rendered from a scene camera: the table plane (textured or flat) with every object
drawn as a disc of its colour at its centre's depth, plus a segmentation image. Videos show a
solid square (colour :data:`SQUARE_RGB`, never produced by the textures here) whose centre
follows a known world path, with per-frame depth, so a tracker's answer can be compared with
the truth. Conventions: world frame ``W`` (z up), ``X_WC`` the camera in the world with OpenCV
axes; pixel ``(row i, column j)`` has its centre at image coordinates ``(u, v) = (j, i)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.camera import back_project, project
from caster_core.errors import BadInputError
from caster_core.specs import CameraSpec, SceneSpec, TaskSpec
from caster_core.testing.fixtures import tiny_task
from caster_core.types import CameraIntrinsics, ObjectTrack, Observation, Video

__all__ = [
    "SQUARE_RGB",
    "TABLE_RGB",
    "SquareScene",
    "back_project",
    "camera_of",
    "lifted_path",
    "object_radius",
    "path_track",
    "poses_over_time",
    "project",
    "render_scene",
    "render_square_video",
    "scene_poses",
    "square_masks",
    "square_scene",
    "task_path",
]

SQUARE_RGB: tuple[int, int, int] = (255, 0, 255)
"""Colour of the synthetic square; the textures here stay within 40..215 per channel."""

TABLE_RGB: tuple[int, int, int] = (170, 150, 120)
"""Flat table colour of untextured renders."""

F = NDArray[np.float64]


# --- cameras ----------------------------------------------------------------------------------


def camera_of(scene: SceneSpec, name: str) -> tuple[CameraIntrinsics, F]:
    """Intrinsics and ``X_WC`` (4x4) of the scene camera ``name``; unknown -> BadInputError."""
    cameras = {camera.name: camera for camera in scene.cameras}
    if name not in cameras:
        raise BadInputError(f"no camera named '{name}' in the scene; cameras: {sorted(cameras) or 'none'}")
    camera: CameraSpec = cameras[name]
    return camera.intrinsics(), camera.X_WC()


# --- scenes -----------------------------------------------------------------------------------


def object_radius(shape: Any) -> float:
    """A contact/drawing radius (m) of an object shape: half its largest horizontal extent."""
    kind = shape.type
    if kind == "box":
        return 0.5 * max(shape.size[0], shape.size[1])
    if kind in ("cylinder", "capsule", "sphere"):
        return float(shape.radius)
    if kind == "ellipsoid":
        return float(max(shape.radii[0], shape.radii[1]))
    if kind == "mesh":
        return 0.05 * float(shape.scale)  # no geometry is read here
    from caster_core.shapes import part_aabb, shape_parts  # a container: its parts' footprint

    boxes = [part_aabb(part) for part in shape_parts(shape)]
    extent = np.max([b[1] for b in boxes], axis=0) - np.min([b[0] for b in boxes], axis=0)
    return 0.5 * float(max(extent[0], extent[1]))


def scene_poses(scene: SceneSpec) -> tuple[tuple[str, ...], F]:
    """Object names and initial poses ``X_WO`` ``(M, 7)`` of the scene."""
    poses = np.array([obj.pose for obj in scene.objects], float).reshape(-1, 7)
    return scene.object_names(), poses


def render_scene(
    scene: SceneSpec,
    camera: str,
    positions_W: F | None = None,
    texture_seed: int | None = None,
) -> Observation:
    """An RGB-D picture with segmentation from the scene camera ``camera``.

    The table top is the plane ``z = table.height`` (flat :data:`TABLE_RGB`, or a random 4x4-px
    texture in 40..215 when ``texture_seed`` is given); depth is 0 where a ray misses it. Each
    object is a disc of radius :func:`object_radius` at its centre (``positions_W`` ``(M, 3)``,
    default the scene poses), at the centre's depth, drawn over the table and z-buffered
    against the other objects (the table, which objects stand on, never hides them). Segmentation ids are the
    object's index + 1 (0 = background), ``labels`` maps them to names.
    """
    intrinsics, X_WC = camera_of(scene, camera)
    H, W = intrinsics.height, intrinsics.width
    rows, cols = np.mgrid[0:H, 0:W].astype(float)
    rays_C = np.stack([(cols - intrinsics.cx) / intrinsics.fx, (rows - intrinsics.cy) / intrinsics.fy, np.ones_like(cols)], -1)
    rays_W = rays_C @ X_WC[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (scene.table.height - X_WC[2, 3]) / rays_W[..., 2]
    depth = np.where(np.isfinite(t) & (t > 0), t, 0.0)  # camera-z of a ray (x, y, 1) is t
    if texture_seed is None:
        rgb = np.broadcast_to(np.array(TABLE_RGB, np.uint8), (H, W, 3)).copy()
    else:
        texture = np.random.default_rng(texture_seed).integers(40, 216, size=(H // 4 + 1, W // 4 + 1, 3), dtype=np.uint8)
        rgb = np.repeat(np.repeat(texture, 4, axis=0), 4, axis=1)[:H, :W].copy()
    segmentation = np.zeros((H, W), np.int32)
    labels: dict[int, str] = {}
    names, poses = scene_poses(scene)
    centres = poses[:, :3] if positions_W is None else np.asarray(positions_W, float).reshape(-1, 3)
    zbuffer = np.full((H, W), np.inf)
    uv, z = project(centres, intrinsics, X_WC)
    for index, obj in enumerate(scene.objects):
        labels[index + 1] = names[index]
        if not np.isfinite(uv[index]).all():
            continue
        radius_px = max(object_radius(obj.shape) * intrinsics.fx / z[index], 0.5)
        disc = ((cols - uv[index, 0]) ** 2 + (rows - uv[index, 1]) ** 2 <= radius_px**2) & (z[index] < zbuffer)
        rgb[disc] = np.round(np.asarray(obj.rgba[:3]) * 255).astype(np.uint8)
        zbuffer[disc] = z[index]
        segmentation[disc] = index + 1
    depth = np.where(np.isfinite(zbuffer), zbuffer, depth).astype(np.float32)
    return Observation(rgb=rgb, depth=depth, intrinsics=intrinsics, X_WC=X_WC, segmentation=segmentation, labels=labels)


# --- the moving square ------------------------------------------------------------------------


def lifted_path(start_W: F, end_W: F, num_frames: int, seed: int) -> F:
    """Positions ``(T, 3)`` (m, in ``W``) from ``start_W`` to ``end_W``, lifted in the middle.

    The seed sets the lift height (8-20 cm) and the timing: the motion starts at 5-25 % and
    ends at 75-95 % of the clip, with a smoothstep in between.
    """
    rng = np.random.default_rng(seed)
    lift_m = rng.uniform(0.08, 0.20)
    t0, t1 = rng.uniform(0.05, 0.25), rng.uniform(0.75, 0.95)
    tau = np.linspace(0.0, 1.0, num_frames) if num_frames > 1 else np.zeros(1)
    s = np.clip((tau - t0) / (t1 - t0), 0.0, 1.0)
    s = s * s * (3.0 - 2.0 * s)
    start_W, end_W = np.asarray(start_W, float), np.asarray(end_W, float)
    path = start_W + s[:, None] * (end_W - start_W)
    path[:, 2] += 4.0 * lift_m * s * (1.0 - s)
    return path


def task_path(task: TaskSpec, num_frames: int, seed: int) -> F:
    """:func:`lifted_path` of the task's first target from its scene position to the first
    context object's (back to where it started when the task has no context)."""
    names, poses = scene_poses(task.scene)
    start = poses[names.index(task.targets[0]), :3]
    end = poses[names.index(task.context[0]), :3] if task.context else start
    return lifted_path(start, end, num_frames, seed)


def render_square_video(
    observation: Observation,
    path_W: F,
    fps: float,
    square_px: int = 6,
    rgb: Sequence[int] = SQUARE_RGB,
    provenance: Mapping[str, Any] | None = None,
) -> Video:
    """A video of ``observation`` with a ``square_px`` square of colour ``rgb`` centred on the
    projection of each position of ``path_W`` ``(T, 3)``; depth is the observation's, with the
    square's camera depth where the square is drawn. Pixels whose centres lie within half a
    side of the projected centre are drawn; a point behind the camera draws nothing."""
    path_W = np.asarray(path_W, float).reshape(-1, 3)
    T = path_W.shape[0]
    H, W = observation.rgb.shape[:2]
    frames = np.repeat(observation.rgb[None], T, axis=0)
    depth = np.repeat(observation.depth[None], T, axis=0)
    uv, z = project(path_W, observation.intrinsics, observation.X_WC)
    cols = np.arange(W, dtype=float)
    rows = np.arange(H, dtype=float)
    half = 0.5 * square_px
    colour = np.asarray(rgb, np.uint8)
    for t in range(T):
        if not np.isfinite(uv[t]).all():
            continue
        inside = (np.abs(rows - uv[t, 1]) < half)[:, None] & (np.abs(cols - uv[t, 0]) < half)[None, :]
        frames[t][inside] = colour
        depth[t][inside] = z[t]
    return Video(frames=frames, fps=fps, depth=depth, provenance=provenance or {})


def square_masks(frames: NDArray[np.uint8], rgb: Sequence[int] = SQUARE_RGB, tolerance: int = 30) -> NDArray[np.bool_]:
    """``bool (T, H, W)``: pixels of ``frames`` ``(T, H, W, 3)`` within ``tolerance`` of ``rgb``
    in every channel."""
    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or len(rgb) != frames.shape[-1]:
        difference = np.abs(np.asarray(frames, np.int16) - np.asarray(rgb, np.int16))
        return np.all(difference <= tolerance, axis=-1)
    # the same test channel by channel on the uint8 planes, without an int16 copy of the video
    mask = np.ones(frames.shape[:-1], bool)
    for channel, value in enumerate(np.asarray(rgb, np.int16).tolist()):
        low, high = max(value - tolerance, 0), min(value + tolerance, 255)
        if low > high:
            return np.zeros(frames.shape[:-1], bool)
        plane = frames[..., channel]
        mask &= (plane >= low) & (plane <= high)
    return mask


@dataclass(frozen=True, eq=False)
class SquareScene:
    """A synthetic case with its truth: the task, the observation the video starts from, the
    video, and the square's world path ``path_W`` ``(T, 3)`` (the task's first target)."""

    task: TaskSpec
    observation: Observation
    video: Video
    path_W: F


def square_scene(seed: int = 0, num_frames: int = 24, fps: float = 24.0, square_px: int = 6) -> SquareScene:
    """The tiny task seen from its 64x48 ``front`` camera (textured table, objects drawn), and
    a video of the block's square moving to the bowl along :func:`task_path` for ``seed``. The
    square stays fully inside the image for every seed."""
    task = tiny_task()
    observation = render_scene(task.scene, "front", texture_seed=seed)
    path = task_path(task, num_frames, seed)
    video = render_square_video(observation, path, fps, square_px, provenance={"generator": "synthetic", "seed": seed})
    return SquareScene(task, observation, video, path)


# --- tracks and poses -------------------------------------------------------------------------


def path_track(path_W: F, quat_WO: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> ObjectTrack:
    """A fully visible, fully confident track following positions ``(T, 3)`` with the constant
    orientation ``quat_WO`` ``[qw, qx, qy, qz]``."""
    path_W = np.asarray(path_W, float).reshape(-1, 3)
    T = path_W.shape[0]
    poses = np.concatenate([path_W, np.broadcast_to(np.asarray(quat_WO, float), (T, 4))], axis=1)
    return ObjectTrack(poses_W=poses, visibility=np.ones(T, bool), confidence=np.ones(T))


def poses_over_time(scene: SceneSpec, tracks: Mapping[str, ObjectTrack], num_frames: int) -> tuple[tuple[str, ...], F]:
    """Object names and poses ``(T, M, 7)`` in ``W``: tracked objects follow their tracks,
    the others stay at their scene poses."""
    names, poses = scene_poses(scene)
    out = np.repeat(poses[None], num_frames, axis=0)
    for index, name in enumerate(names):
        if name in tracks:
            out[:, index] = tracks[name].poses_W
    return names, out


# --- expectations -----------------------------------------------------------------------------
