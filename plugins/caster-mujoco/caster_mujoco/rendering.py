"""Offscreen rendering of the twin: RGB, depth (metres) and per-object segmentation.

MuJoCo renders through OpenGL; without a display it needs ``MUJOCO_GL=egl`` (the package
default on Linux, Mesa's llvmpipe on a CPU) or ``MUJOCO_GL=osmesa``. Shadows are off unless the
config asks for them (they dominate the CPU cost); reflections and multisampling are always off.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, PluginLoadError
from caster_core.geometry import is_valid_pose, quat_to_matrix
from caster_core.types import Observation
from caster_mujoco.model import BuiltModel
from caster_mujoco.specs import MujocoConfig

_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


_GLFW_VALUES = ("", "glfw", "enable", "enabled", "on", "true", "1")


def _backend_seen() -> str | None:
    """The lower-cased MUJOCO_GL value MuJoCo chose its GL back end by (read when ``mujoco`` was
    first imported), or ``None`` when these bindings do not say."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return None
    seen = getattr(gl_context, "_MUJOCO_GL", None)
    return seen if isinstance(seen, str) else None


def _describe(seen: str | None) -> str:
    if seen is None:
        return os.environ.get("MUJOCO_GL", "(unset)")
    return repr(seen) if seen else "(blank when mujoco was imported: glfw, which needs a display)"


def _check_display(seen: str | None) -> None:
    """GLFW without a display aborts the whole process on the second context; refuse it first."""
    if seen in _GLFW_VALUES and sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise PluginLoadError(
            f"mujoco renders through GLFW here (MUJOCO_GL={_describe(seen)}) but there is no display",
            "set MUJOCO_GL=egl (or osmesa) before anything imports mujoco, or run with a DISPLAY",
        )


def colour_pass_depth(renderer: Any, model: mujoco.MjModel) -> Callable[[NDArray[np.float32]], None] | None:
    """A function that writes the depth (m) of the colour frame just rendered into an ``(H, W)``
    array, the same values as a separate depth pass gives, or ``None`` when it cannot: a
    transparent geom in the scene writes no depth in the colour pass (the depth pass draws it
    opaque), or the renderer lacks the internals it reads. Reading the depth buffer the colour
    pass already filled saves a second render and read-back per frame (on llvmpipe the depth
    pass cost as much as the colour pass). Call it after ``update_scene``."""
    scene = renderer.scene
    context, rect = getattr(renderer, "_mjr_context", None), getattr(renderer, "_rect", None)
    geoms = (scene.geoms[i] for i in range(scene.ngeom))
    if context is None or rect is None or any(g.rgba[3] < 1.0 or g.transparent for g in geoms):
        return None
    flip = bool(getattr(renderer, "_gl_context", None))  # EGL, OSMesa and GLFW images come upside down
    orthographic = bool(scene.camera[0].orthographic)
    extent = model.stat.extent
    # MuJoCo's Renderer.render depth conversion, term by term, so the values are identical
    znear, zfar = np.float32(model.vis.map.znear * extent), np.float32(model.vis.map.zfar * extent)
    c_coef = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
    d_coef = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
    buffer = np.empty((renderer.height, renderer.width), dtype=np.float32)
    metric = np.empty(buffer.shape, dtype=np.float64)  # in place: no temporaries per frame

    def read(out: NDArray[np.float32]) -> None:
        mujoco.mjr_readPixels(None, buffer, rect, context)
        if orthographic:
            np.multiply(buffer, zfar - znear, out=metric, dtype=np.float64)
            np.subtract(zfar, metric, out=metric)
        else:
            np.add(buffer, c_coef, out=metric, dtype=np.float64)
            np.divide(d_coef, metric, out=metric)
        np.copyto(out, metric[::-1] if flip else metric, casting="same_kind")

    return read


class SceneRenderer:
    """Renders states of one compiled model from its scene cameras; one GL context per image size."""

    def __init__(self, built: BuiltModel, config: MujocoConfig) -> None:
        self.built = built
        self._shadows = config.shadows
        self._renderers: dict[tuple[int, int], Any] = {}
        self._scratch: mujoco.MjData | None = None

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers = {}

    def _camera(self, name: str) -> tuple[int, Any]:
        if name not in self.built.cameras:
            known = ", ".join(sorted(self.built.cameras)) or "none"
            raise BadInputError(f"render: the scene has no camera '{name}'", f"scene cameras: {known}")
        spec = next(c for c in self.built.scene.cameras if c.name == name)
        return self.built.cameras[name], spec

    def _renderer(self, width: int, height: int) -> Any:
        key = (width, height)
        if key not in self._renderers:
            seen = _backend_seen()
            _check_display(seen)
            try:
                renderer = mujoco.Renderer(self.built.model, height=height, width=width)
            except Exception as exc:  # noqa: BLE001 - GL back ends fail in many ways (missing libraries, no device)
                raise PluginLoadError(
                    f"mujoco cannot open an offscreen GL context (MUJOCO_GL={_describe(seen)}): {type(exc).__name__}: {exc}",
                    "apt-get install libegl1 libgl1-mesa-dri and keep MUJOCO_GL=egl, or install libosmesa6 and set "
                    "MUJOCO_GL=osmesa (set it before anything imports mujoco)",
                ) from exc
            flags = renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(self._shadows)
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
            self._renderers[key] = renderer
        return self._renderers[key]

    def _rgb(self, renderer: Any, data: mujoco.MjData, camera_id: int) -> NDArray[np.uint8]:
        renderer.update_scene(data, camera=camera_id)
        return np.array(renderer.render(), dtype=np.uint8)

    def render(self, data: mujoco.MjData, camera: str) -> Observation:
        """An :class:`Observation` of ``data``'s current state (forward kinematics done)."""
        camera_id, spec = self._camera(camera)
        renderer = self._renderer(spec.width, spec.height)
        rgb = self._rgb(renderer, data, camera_id)
        try:
            renderer.enable_depth_rendering()
            renderer.update_scene(data, camera=camera_id)
            depth = np.array(renderer.render(), dtype=np.float32)
        finally:
            renderer.disable_depth_rendering()
        model = self.built.model
        far = model.vis.map.zfar * model.stat.extent
        depth[~np.isfinite(depth) | (depth >= 0.999 * far)] = 0.0
        try:
            renderer.enable_segmentation_rendering()
            renderer.update_scene(data, camera=camera_id)
            raw = np.array(renderer.render())
        finally:
            renderer.disable_segmentation_rendering()
        ids, types = raw[..., 0], raw[..., 1]
        is_geom = (types == _GEOM) & (ids >= 0) & (ids < model.ngeom)
        segmentation = np.where(is_geom, self.built.geom_label[np.clip(ids, 0, model.ngeom - 1)], 0).astype(np.int32)
        return Observation(
            rgb=rgb, depth=depth, intrinsics=spec.intrinsics(), X_WC=spec.X_WC(),
            segmentation=segmentation, labels=dict(self.built.labels),
        )

    def render_states(self, states: NDArray[np.float64], camera: str) -> NDArray[np.uint8]:
        """RGB frames ``uint8 (T, H, W, 3)`` of full physics states ``(T, S)``."""
        camera_id, spec = self._camera(camera)
        renderer = self._renderer(spec.width, spec.height)
        model = self.built.model
        if self._scratch is None:
            self._scratch = mujoco.MjData(model)
        data = self._scratch
        frames = np.empty((states.shape[0], spec.height, spec.width, 3), dtype=np.uint8)
        for t, state in enumerate(states):
            mujoco.mj_setState(model, data, state, _FULL)
            mujoco.mj_forward(model, data)
            frames[t] = self._rgb(renderer, data, camera_id)
        return frames

    def _object_geoms(self) -> list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]]:
        """Per movable object: its geom ids ``(G,)``, their positions ``(G, 3)`` and rotation
        matrices ``(G, 3, 3)`` in the object's body frame ``O``."""
        model = self.built.model
        out = []
        for name in self.built.object_names:
            body = model.body(f"object/{name}").id
            ids = np.flatnonzero(model.geom_bodyid == body)
            out.append((ids, model.geom_pos[ids].copy(), quat_to_matrix(model.geom_quat[ids])))
        return out

    def render_poses(
        self,
        data: mujoco.MjData,
        camera: str,
        object_poses: NDArray[np.float64],
        robot_q: NDArray[np.float64] | None = None,
        *,
        with_depth: bool = True,
        with_segmentation: bool = True,
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32] | None, NDArray[np.int32] | None]:
        """Frames of the scene with the movable objects at ``object_poses`` ``(T, M, 7)`` (``X_WO``
        in ``W``, ``M`` = ``built.object_names``) and everything else as in ``data`` (the arm at
        ``robot_q`` ``(J,)`` rad when given). Returns RGB ``uint8 (T, H, W, 3)``, depth
        ``float32 (T, H, W)`` m (0 = nothing hit) and segmentation ``int32 (T, H, W)``, the
        last two ``None`` when not asked for. No physics runs: the geoms are placed directly, and a
        frame whose poses equal the previous frame's is copied from it instead of rendered."""
        camera_id, spec = self._camera(camera)
        model = self.built.model
        M = len(self.built.object_names)
        poses = np.asarray(object_poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (M, 7) or poses.shape[0] < 1:
            raise BadInputError(
                f"render_poses: object_poses must be (T, {M}, 7) for objects {list(self.built.object_names)}, got {poses.shape}",
                "one pose [x, y, z, qw, qx, qy, qz] in W per movable object per frame",
            )
        if not is_valid_pose(poses, atol=1e-3):
            raise BadInputError("render_poses: object_poses must be finite with unit quaternions")
        scratch = mujoco.MjData(model)
        scratch.qpos[:] = data.qpos
        if robot_q is not None:
            q = np.asarray(robot_q, dtype=np.float64)
            if q.shape != (self.built.num_joints,) or not np.all(np.isfinite(q)):
                raise BadInputError(f"render_poses: robot_q must be ({self.built.num_joints},) finite joint angles, got {q.shape}")
            scratch.qpos[self.built.arm_qpos] = q
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_camlight(model, scratch)
        geoms = self._object_geoms()
        R_WO = quat_to_matrix(poses[..., 3:])  # (T, M, 3, 3)
        T = poses.shape[0]
        renderer = self._renderer(spec.width, spec.height)

        def place(t: int) -> None:
            for m, (ids, p_OG, R_OG) in enumerate(geoms):
                scratch.geom_xpos[ids] = p_OG @ R_WO[t, m].T + poses[t, m, :3]
                scratch.geom_xmat[ids] = (R_WO[t, m] @ R_OG).reshape(-1, 9)
            renderer.update_scene(scratch, camera=camera_id)

        # a frame whose poses equal the previous frame's is that frame again (the renderer is deterministic)
        repeat = np.zeros(T, dtype=bool)
        repeat[1:] = np.all(poses[1:] == poses[:-1], axis=(1, 2))
        rgb = np.empty((T, spec.height, spec.width, 3), dtype=np.uint8)
        depth = np.empty((T, spec.height, spec.width), dtype=np.float32) if with_depth else None
        read_depth = None  # reads the depth of the colour pass, when that is the depth pass's
        for t in range(T):
            if repeat[t]:
                rgb[t] = rgb[t - 1]
                if read_depth is not None:
                    depth[t] = depth[t - 1]
                continue
            place(t)
            if t == 0 and with_depth:
                read_depth = colour_pass_depth(renderer, model)
            renderer.render(out=rgb[t])
            if read_depth is not None:
                read_depth(depth[t])
        if depth is not None and read_depth is None:
            try:
                renderer.enable_depth_rendering()
                for t in range(T):
                    if repeat[t]:
                        depth[t] = depth[t - 1]
                        continue
                    place(t)
                    depth[t] = renderer.render()
            finally:
                renderer.disable_depth_rendering()
        if depth is not None:
            far = 0.999 * model.vis.map.zfar * model.stat.extent
            for frame in depth:
                frame[~np.isfinite(frame) | (frame >= far)] = 0.0
        segmentation = None
        if with_segmentation:
            segmentation = np.empty((T, spec.height, spec.width), dtype=np.int32)
            try:
                renderer.enable_segmentation_rendering()
                for t in range(T):
                    if repeat[t]:
                        segmentation[t] = segmentation[t - 1]
                        continue
                    place(t)
                    raw = renderer.render()
                    ids, types = raw[..., 0], raw[..., 1]
                    is_geom = (types == _GEOM) & (ids >= 0) & (ids < model.ngeom)
                    segmentation[t] = np.where(is_geom, self.built.geom_label[np.clip(ids, 0, model.ngeom - 1)], 0)
            finally:
                renderer.disable_segmentation_rendering()
        return rgb, depth, segmentation
