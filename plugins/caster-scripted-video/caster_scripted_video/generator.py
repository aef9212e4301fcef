"""The ``scripted`` VideoGenerator: a scripted strategy (:mod:`.strategies`), the error model
(:mod:`.script`), frames rendered by the twin's ``render_poses`` and a drawn hand (:mod:`.hand`).

The twin is built once per (scene, camera, texture setting) and cached (the four most recent);
the simulator plugin named in the config is built through the registry, never imported. The
render camera is the observation's own pose and intrinsics (``camera: null``) or a named scene
camera at the observation's image size, so the first frame shows the observed view.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, PluginLoadError
from caster_core.geometry import matrix_to_pose
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import CameraSpec, IntrinsicsSpec, ProceduralTexture, SceneSpec, TaskSpec
from caster_core.standardize import check_clock
from caster_core.types import GroundTruth, Observation, Video
from caster_scripted_video.hand import draw_hand
from caster_scripted_video.script import Script, make_script, streams
from caster_scripted_video.specs import ScriptedConfig

RENDER_CAMERA = "scripted_view"
CACHE_SIZE = 4
VANISH_DROP_M = 5.0
"""How far (m) below its pose a vanished object is drawn: out of every camera's view."""


def textured_scene(scene: SceneSpec, texture: bool) -> SceneSpec:
    """``scene`` with a fine noise texture (its colour and a darker shade, 8 mm cells) on every
    untextured object, or with every texture removed when ``texture`` is false."""
    objects = []
    for index, obj in enumerate(scene.objects):
        if not texture:
            objects.append(obj.model_copy(update={"texture": None}))
        elif obj.texture is None:
            dark = tuple(max(0.0, 0.7 * c) for c in obj.rgba[:3]) + (obj.rgba[3],)
            tex = ProceduralTexture(type="noise", colors=(obj.rgba, dark), period_m=0.008, seed=index)
            objects.append(obj.model_copy(update={"texture": tex}))
        else:
            objects.append(obj)
    return scene.model_copy(update={"objects": tuple(objects)})


def render_camera(scene: SceneSpec, observation: Observation, camera: str | None) -> CameraSpec:
    """The camera the frames are rendered from, at the observation's image size."""
    W, H = observation.intrinsics.width, observation.intrinsics.height
    if camera is None:
        k = observation.intrinsics
        return CameraSpec(name=RENDER_CAMERA, width=W, height=H, pinhole=IntrinsicsSpec(fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy),
                          pose=tuple(float(v) for v in matrix_to_pose(observation.X_WC)))
    found = next((c for c in scene.cameras if c.name == camera), None)
    if found is None:
        raise BadInputError(f"scripted: the scene has no camera '{camera}'",
                            f"scene cameras: {', '.join(c.name for c in scene.cameras) or 'none'}; or camera: null")
    k = found.intrinsics()
    sx, sy = W / k.width, H / k.height
    return CameraSpec(name=RENDER_CAMERA, width=W, height=H,
                      pinhole=IntrinsicsSpec(fx=k.fx * sx, fy=k.fy * sy, cx=k.cx * sx, cy=k.cy * sy),
                      pose=tuple(float(v) for v in matrix_to_pose(found.X_WC())))


class ScriptedVideoGenerator:
    """VideoGenerator ``scripted`` (see docs/video-generators/scripted.md)."""

    def __init__(self, config: ScriptedConfig) -> None:
        self.config = config
        self.knobs = config.knobs()
        self._twins: OrderedDict[str, Any] = OrderedDict()

    def _twin(self, scene: SceneSpec) -> Any:
        key = scene.model_dump_json()
        if key in self._twins:
            self._twins.move_to_end(key)
            return self._twins[key]
        registry = Registry.discover()
        spec = registry.get(Kind.SIMULATOR, self.config.simulator)
        if "pose_render" not in spec.capabilities:
            raise PluginLoadError(
                f"scripted: simulator '{self.config.simulator}' cannot render given poses (no capability pose_render)",
                "set simulator: mujoco (plugins/caster-mujoco)",
            )
        simulator = spec.create(None)
        simulator.load(scene)
        self._twins[key] = simulator
        while len(self._twins) > CACHE_SIZE:
            _, old = self._twins.popitem(last=False)
            close = getattr(old, "close", None)
            if callable(close):
                close()
        return simulator

    def script(self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float) -> Script:
        """The script of video ``seed`` (no rendering)."""
        check_clock(num_frames, fps)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise BadInputError(f"seed must be a whole number >= 0, got {seed!r}", "pipelines ask for seeds 0 .. num_videos - 1")
        return make_script(task, seed, num_frames, float(fps), self.knobs, observation.X_WC[:3, 3])

    def generate(self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float) -> Video:
        return self.generate_with_truth(task, observation, seed, num_frames, fps)[0]

    def generate_with_truth(
        self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float
    ) -> tuple[Video, GroundTruth]:
        started = time.perf_counter()
        script = self.script(task, observation, seed, num_frames, fps)
        camera = render_camera(task.scene, observation, self.config.camera)
        scene = textured_scene(task.scene, self.config.texture).model_copy(update={"cameras": (camera,)})
        twin = self._twin(scene)
        if tuple(twin.object_names) != script.names:
            raise BadInputError(f"scripted: the twin's objects {twin.object_names} are not the scene's movable objects {script.names}")
        want_depth = self.config.depth != "none"
        shown, morphed = self._appearance(script)
        rgb, depth, segmentation = twin.render_poses(RENDER_CAMERA, shown, None, with_depth=want_depth,
                                                     with_segmentation=morphed is not None or self.config.visibility_truth)
        frames = np.asarray(rgb, dtype=np.uint8)  # fresh arrays of the renderer: drawn on in place
        depth = np.asarray(depth, dtype=np.float32) if want_depth else None
        labels = {name: [o.name for o in scene.objects].index(name) + 1 for name in script.names}  # segmentation ids
        if morphed is not None:
            name, frames_changed = morphed
            for t in frames_changed:  # another thing in the object's place: its colours turned round
                pixels = segmentation[t] == labels[name]
                frames[t][pixels] = 255 - frames[t][pixels][:, [1, 2, 0]]
        hand_masks = self._draw_hands(frames, depth, script, camera) if self.config.hand else {}
        if depth is not None and self.config.depth == "monocular":
            depth = self._monocular(depth, streams(seed, task.name)["depth"])
        provenance = {
            "generator": "scripted",
            "profile": self.config.profile,
            "knobs": dict(self.knobs),
            "seed": int(seed),
            "task": task.name,
            "simulator": self.config.simulator,
            "camera": self.config.camera,
            "depth": self.config.depth,
            "texture": self.config.texture,
            "hand": self.config.hand,
            "num_frames": int(num_frames),
            "fps": float(fps),
        }
        for array in (frames, depth):  # handed over: the Video takes them without a copy
            if array is not None:
                array.setflags(write=False)
        video = Video(frames=frames, fps=float(fps), depth=depth, provenance=json.loads(json.dumps(provenance)))
        flags = dict(script.flags)
        if self.config.visibility_truth:
            flags.update(occluded_flags(segmentation, hand_masks, labels, self.config.occluded_share))
        truth = GroundTruth(
            object_names=script.names, object_poses=script.poses, nominal_poses=script.nominal,
            hand_poses=script.hand_poses, hand_visible=script.hand_visible, error_flags=flags,
            knobs=dict(self.knobs), wrong_goal=script.wrong_goal,
            metadata=json.loads(json.dumps({
                "strategy": script.strategy, "events": script.events, "profile": self.config.profile,
                "seed": int(seed), "render_s": round(time.perf_counter() - started, 3),
            })),
        )
        return video, truth

    def _appearance(self, script: Script) -> tuple[NDArray[np.float64], tuple[str, NDArray[np.intp]] | None]:
        """The poses to draw (a vanished object moved far below the table in its frames) and,
        when the script morphs an object, its name and frames."""
        shown, morphed = script.poses, None
        for label in ("vanish", "morph"):
            event = script.events.get(label)
            if not event:
                continue
            frames = np.flatnonzero(script.flags[label])
            if label == "vanish":
                shown = shown.copy()
                shown[frames, script.names.index(event["object"]), 2] -= VANISH_DROP_M
            else:
                morphed = (event["object"], frames)
        return shown, morphed

    def _draw_hands(self, frames: NDArray[np.uint8], depth: NDArray[np.float32] | None, script: Script,
                    camera: CameraSpec) -> dict[int, NDArray[np.bool_]]:
        """Draw the hand into the frames (and its depth); returns its mask per frame drawn
        when ``visibility_truth`` asks for them."""
        X_CW = np.asarray(np.linalg.inv(camera.X_WC()))
        intrinsics = camera.intrinsics()
        keep = self.config.visibility_truth
        mask = np.zeros(frames.shape[1:3], np.uint8) if depth is not None or keep else None
        masks: dict[int, NDArray[np.bool_]] = {}
        for t in np.flatnonzero(script.hand_visible):
            if mask is not None:
                mask[:] = 0
            z = draw_hand(frames[t], script.palm[t], script.finger_dir[t], script.arm_dir, X_CW, intrinsics,
                          script.skin, mask)
            if z is not None and depth is not None and mask is not None:
                depth[t][mask > 0] = z
            if keep and mask is not None:
                masks[int(t)] = mask > 0
        return masks

    def _monocular(self, depth: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.float32]:
        """``a * depth + b`` times ``1 + noise`` where depth is known (0 stays 0), in place.

        ``noise`` is one per-pixel field ``(H, W)`` for the whole clip: an estimator shown the
        same still background gives the same error in every frame. (Fresh noise per frame and
        pixel carries ~6 bits per pixel that no stored form can drop: ~30 MB per 121-frame
        640x480 clip at float16; with one field a still background stores as zeros.)"""
        c = self.config
        a = rng.uniform(*sorted(c.depth_scale_range))
        b = rng.uniform(*sorted(c.depth_shift_range_m))
        factor = rng.standard_normal(depth.shape[1:], dtype=np.float32)
        factor *= np.float32(c.depth_noise)
        factor += np.float32(1.0)
        for frame in depth:  # frame by frame: no temporaries of the clip's size
            unknown = frame <= 0
            frame *= np.float32(a)
            frame += np.float32(b)
            frame *= factor
            np.maximum(frame, 0.0, out=frame)
            frame[unknown] = 0.0
        return depth


def occluded_flags(segmentation: NDArray[np.int32], hand_masks: dict[int, NDArray[np.bool_]], labels: dict[str, int],
                   share: float) -> dict[str, NDArray[np.bool_]]:
    """``occluded:<object>`` ``(T,)`` per object: the frames where less than ``share`` of the
    pixels it covers without the hand are left once the hand is drawn, or where it covers none
    (out of view, hidden by other objects, vanished)."""
    T = segmentation.shape[0]
    flags = {}
    for name, label in labels.items():
        flag = np.zeros(T, bool)
        for t in range(T):
            pixels = segmentation[t] == label
            total = int(pixels.sum())
            left = int((pixels & ~hand_masks[t]).sum()) if t in hand_masks else total
            flag[t] = total == 0 or left < share * total
        flags[f"occluded:{name}"] = flag
    return flags


__all__ = ["ScriptedVideoGenerator", "occluded_flags", "textured_scene", "render_camera"]
