"""Images of the twin: RGB, depth (metres) and per-object segmentation from scene cameras.

Rendering happens in a kinematic world of its own (one Bullet client, no physics): the robot
(its collision meshes, as in the physics world, grey with dark fingers), the table, the floor
and every convex part of every scene object as a separate visual-only body placed at its object's
pose, so any object
poses can be drawn, also ones a hinge could not reach. The EGL renderer plugin (OpenGL; Mesa's
llvmpipe on a CPU) must be loaded before any body exists, so it is loaded when the world is
created; ``renderer: auto`` falls back to Bullet's TinyRenderer (CPU) when it does not load.

Cameras. A scene camera's ``X_WC`` (OpenCV axes) becomes Bullet's view matrix through the
OpenGL camera axes (x right, y up, z backwards: ``X_WC * diag(1, -1, -1)``), and its pinhole
intrinsics a projection matrix with the same focal lengths and principal point (near 0.01 m,
far 20 m). Depth is the z-buffer turned back into metres along the optical axis, 0 where
nothing is hit. Segmentation is the scene object index + 1, 0 for robot, table, floor and
background. Textures are drawn by Bullet's per-shape texture coordinates (one copy of the image
per primitive face; convex mesh parts have no coordinates and show the image's first colour).
"""

from __future__ import annotations

import pkgutil
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, PluginLoadError
from caster_core.geometry import compose_poses, invert_pose, is_valid_pose, normalize_quat
from caster_core.scene import CameraSpec, ImageTexture
from caster_core.specs import SceneSpec
from caster_pybullet.bullet import pb, quiet_stdout
from caster_pybullet.plan import LinkPlan, PartPlan, ScenePlan
from caster_pybullet.specs import PybulletConfig
from caster_pybullet.world import FLOOR_BELOW_TABLE_M, TABLE_THICKNESS_M, cache_dir, hull_obj, robot_urdf, to_bullet

NEAR_M = 0.01
FAR_M = 20.0
ROBOT_RGBA = (0.92, 0.92, 0.92, 1.0)
FINGER_RGBA = (0.25, 0.25, 0.25, 1.0)
TABLE_RGBA = (0.62, 0.50, 0.38, 1.0)
FLOOR_RGBA = (0.45, 0.45, 0.48, 1.0)
CELL_PX = 16


def view_matrix(X_WC: NDArray[np.float64]) -> list[float]:
    """Bullet's column-major view matrix of a camera at ``X_WC`` ``(4, 4)`` (OpenCV axes)."""
    X_WG = np.asarray(X_WC, float) @ np.diag([1.0, -1.0, -1.0, 1.0])
    return [float(v) for v in np.linalg.inv(X_WG).T.ravel()]


def projection_matrix(camera: CameraSpec) -> list[float]:
    """Bullet's column-major projection matrix of the camera's pinhole intrinsics."""
    k = camera.intrinsics()
    w, h = float(k.width), float(k.height)
    P = np.array([
        [2.0 * k.fx / w, 0.0, 1.0 - 2.0 * k.cx / w, 0.0],
        [0.0, 2.0 * k.fy / h, 2.0 * k.cy / h - 1.0, 0.0],
        [0.0, 0.0, -(FAR_M + NEAR_M) / (FAR_M - NEAR_M), -2.0 * FAR_M * NEAR_M / (FAR_M - NEAR_M)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return [float(v) for v in P.T.ravel()]


def texture_png(texture: Any) -> str:
    """Path of a PNG of a scene texture (procedural ones drawn from their two colours)."""
    import cv2

    if isinstance(texture, ImageTexture):
        return str(texture.path)
    a, b = (np.round(np.clip(np.asarray(c[:3], float), 0, 1) * 255).astype(np.uint8) for c in texture.colors)
    if texture.type == "checker":
        cells = np.array([[0, 1], [1, 0]])
    elif texture.type == "stripes":
        cells = np.array([[0, 1]])
    else:
        cells = np.random.default_rng(texture.seed).integers(0, 2, size=(8, 8))
    image = np.where(cells[..., None] == 0, a, b).astype(np.uint8)
    image = np.repeat(np.repeat(image, CELL_PX, axis=0), CELL_PX, axis=1)
    path = cache_dir() / f"texture-{texture.type}-{abs(hash(texture.model_dump_json()))}.png"
    if not path.exists():
        cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1]))
    return str(path)


class SceneRenderer:
    """The kinematic render world of one plan (see the module docstring)."""

    def __init__(self, plan: ScenePlan, config: PybulletConfig) -> None:
        self.plan = plan
        self.scene = SceneSpec.model_validate_json(plan.scene_json)
        self.config = config
        self.client = pb.connect(pb.DIRECT)
        self.hardware = False
        if config.renderer in ("auto", "egl"):
            self.hardware = self._load_egl()
            if not self.hardware and config.renderer == "egl":
                self.close()
                raise PluginLoadError("pybullet could not load its EGL renderer plugin",
                                      "apt-get install libegl1 libgl1-mesa-dri, or set renderer: tiny")
        self._build()

    def _load_egl(self) -> bool:
        loader = pkgutil.get_loader("eglRenderer")
        if loader is None:
            return False
        try:
            with quiet_stdout():
                plugin = pb.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=self.client)
        except pb.error:
            return False
        return plugin >= 0

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            with quiet_stdout():
                pb.disconnect(self.client)
        self.client = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown may have torn pybullet down
            pass

    def _build(self) -> None:
        c, plan = self.client, self.plan
        robot = plan.robot
        self.robot = pb.loadURDF(robot_urdf(robot), basePosition=list(plan.X_WB[:3]),
                                 baseOrientation=to_bullet(normalize_quat(plan.X_WB[3:])), useFixedBase=True,
                                 physicsClientId=c)
        names = {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=c)
            names[info[1].decode()] = j
        self.arm = [names[n] for n in robot.arm_joints]
        self.fingers = [names[n] for n in robot.finger_joints]
        for link in range(-1, pb.getNumJoints(self.robot, physicsClientId=c)):
            rgba = FINGER_RGBA if link in self.fingers else ROBOT_RGBA
            pb.changeVisualShape(self.robot, link, rgbaColor=list(rgba), physicsClientId=c)
        table = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.5 * plan.table_size[0], 0.5 * plan.table_size[1],
                                                               0.5 * TABLE_THICKNESS_M], rgbaColor=list(TABLE_RGBA), physicsClientId=c)
        pb.createMultiBody(0.0, -1, table, [plan.table_center[0], plan.table_center[1],
                                            plan.table_height - 0.5 * TABLE_THICKNESS_M], physicsClientId=c)
        floor = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[20.0, 20.0, 0.01], rgbaColor=list(FLOOR_RGBA), physicsClientId=c)
        pb.createMultiBody(0.0, -1, floor, [plan.table_center[0], plan.table_center[1],
                                            plan.table_height - FLOOR_BELOW_TABLE_M - 0.01], physicsClientId=c)
        links: dict[int, LinkPlan] = {link.scene_index: link for body in plan.bodies for link in body.links}
        # one visual-only body per convex part (Bullet caps compound shapes at 16 children),
        # placed at X_WO * X_OP; its segmentation label is its object's
        self.parts: list[tuple[int, int, NDArray[np.float64]]] = []  # (body id, scene index, X_OP)
        self.label_of_body: dict[int, int] = {}
        for index in range(len(links)):
            link = links[index]
            texture = pb.loadTexture(texture_png(link.texture), physicsClientId=c) if link.texture is not None else None
            X_OL = invert_pose(link.X_LO)
            for part in link.parts:
                uid = pb.createMultiBody(0.0, -1, self._visual(part, link), [0.0, 0.0, 0.0], physicsClientId=c)
                if texture is not None:
                    pb.changeVisualShape(uid, -1, textureUniqueId=texture, rgbaColor=[1.0, 1.0, 1.0, link.rgba[3]],
                                         physicsClientId=c)
                self.parts.append((uid, index, compose_poses(X_OL, part.X_LP)))
                self.label_of_body[uid] = index + 1

    def _visual(self, part: PartPlan, link: LinkPlan) -> int:
        """A visual shape of one part, in the part's own frame."""
        c, s, rgba = self.client, part.size, list(link.rgba)
        if part.kind == "box":
            return pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.5 * v for v in s], rgbaColor=rgba, physicsClientId=c)
        if part.kind in ("cylinder", "capsule"):
            kind = pb.GEOM_CYLINDER if part.kind == "cylinder" else pb.GEOM_CAPSULE
            return pb.createVisualShape(kind, radius=s[0], length=s[1], rgbaColor=rgba, physicsClientId=c)
        if part.kind == "sphere":
            return pb.createVisualShape(pb.GEOM_SPHERE, radius=s[0], rgbaColor=rgba, physicsClientId=c)
        return pb.createVisualShape(pb.GEOM_MESH, fileName=hull_obj(part.vertices), meshScale=[1.0, 1.0, 1.0],
                                    rgbaColor=rgba, physicsClientId=c)

    # --- placing and drawing -----------------------------------------------------------------

    def camera(self, name: str) -> CameraSpec:
        for camera in self.scene.cameras:
            if camera.name == name:
                return camera
        known = ", ".join(sorted(c.name for c in self.scene.cameras)) or "none"
        raise BadInputError(f"render: the scene has no camera '{name}'", f"scene cameras: {known}")

    def place(self, object_poses: NDArray[np.float64], robot_q: NDArray[np.float64], finger_m: float) -> None:
        """Put every scene object at ``object_poses`` ``(N, 7)`` (scene order), the arm at
        ``robot_q`` ``(J,)`` and each finger at ``finger_m``."""
        c = self.client
        for uid, index, X_OP in self.parts:
            X_WP = compose_poses(object_poses[index], X_OP)
            pb.resetBasePositionAndOrientation(uid, [float(v) for v in X_WP[:3]], to_bullet(normalize_quat(X_WP[3:])),
                                               physicsClientId=c)
        for j, q in zip(self.arm, robot_q):
            pb.resetJointState(self.robot, j, float(q), physicsClientId=c)
        for j in self.fingers:
            pb.resetJointState(self.robot, j, float(finger_m), physicsClientId=c)

    def draw(self, camera: CameraSpec) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
        """RGB ``(H, W, 3)``, depth ``(H, W)`` m and segmentation ``(H, W)`` of the placed world."""
        w, h = camera.width, camera.height
        with quiet_stdout():
            image = pb.getCameraImage(
                w, h, viewMatrix=view_matrix(camera.X_WC()), projectionMatrix=projection_matrix(camera),
                shadow=int(self.config.shadows), lightDirection=[-0.3, -0.2, 1.0], lightAmbientCoeff=0.55,
                lightDiffuseCoeff=0.45, lightSpecularCoeff=0.05,
                renderer=pb.ER_BULLET_HARDWARE_OPENGL if self.hardware else pb.ER_TINY_RENDERER,
                physicsClientId=self.client,
            )
        rgba = np.asarray(image[2], dtype=np.uint8).reshape(h, w, 4)
        z = np.asarray(image[3], dtype=np.float64).reshape(h, w)
        raw = np.asarray(image[4], dtype=np.int64).reshape(h, w)
        depth = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * z)
        depth[(z >= 1.0 - 1e-7) | ~np.isfinite(depth)] = 0.0
        body = np.where(raw >= 0, raw & ((1 << 24) - 1), -1)
        lookup = np.zeros(max(self.label_of_body, default=0) + 2, dtype=np.int32)
        for uid, label in self.label_of_body.items():
            lookup[uid] = label
        segmentation = np.where((body >= 0) & (body < len(lookup)), lookup[np.clip(body, 0, len(lookup) - 1)], 0)
        return np.ascontiguousarray(rgba[..., :3]), depth.astype(np.float32), segmentation.astype(np.int32)

    def check_poses(self, object_poses: NDArray[np.float64], count: int, names: tuple[str, ...]) -> NDArray[np.float64]:
        poses = np.asarray(object_poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (count, 7) or poses.shape[0] < 1:
            raise BadInputError(
                f"render_poses: object_poses must be (T, {count}, 7) for objects {list(names)}, got {poses.shape}",
                "one pose [x, y, z, qw, qx, qy, qz] in W per movable object per frame",
            )
        if not is_valid_pose(poses, atol=1e-3):
            raise BadInputError("render_poses: object_poses must be finite with unit quaternions")
        return poses
