"""Scoring ``rigid_flow`` on scripted videos with ground truth (tests and
``benchmarks/tracking_accuracy.py``). Plugins are built through the registry only: the
simulator renders the observation from the task's first camera, the ``scripted`` generator
renders the video from the same camera and returns the truth sidecar."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import quat_angle
from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.tasks import resolve_task
from caster_core.types import GroundTruth, ObjectTrack, Observation, Video

__all__ = ["ScriptedCase", "scripted_case", "sized_task", "track_errors"]


@dataclass(frozen=True, eq=False)
class ScriptedCase:
    """A task at a given image size, its observation, a scripted video of it and the truth."""

    task: TaskSpec
    observation: Observation
    video: Video
    truth: GroundTruth


def sized_task(task: TaskSpec, width: int, height: int) -> TaskSpec:
    """``task`` with its first camera at ``width`` x ``height`` (pinhole intrinsics scaled)."""
    camera = task.scene.cameras[0]
    update: dict[str, Any] = {"width": width, "height": height}
    if camera.pinhole is not None:
        sx, sy = width / camera.width, height / camera.height
        k = camera.pinhole
        update["pinhole"] = k.model_copy(update={"fx": k.fx * sx, "fy": k.fy * sy, "cx": k.cx * sx, "cy": k.cy * sy})
    scene = task.scene.model_copy(update={"cameras": (camera.model_copy(update=update), *task.scene.cameras[1:])})
    return task.model_copy(update={"scene": scene})


def scripted_case(task: str | TaskSpec, seed: int, width: int, height: int, num_frames: int, fps: float = 24.0,
                  generator_config: dict[str, Any] | None = None, registry: Registry | None = None,
                  simulator: str = "mujoco") -> ScriptedCase:
    """Render the observation (the task's first camera at ``width`` x ``height``) with
    ``simulator`` and a ``scripted`` video from that camera with its truth."""
    registry = registry or Registry.discover()
    spec = resolve_task(task, registry) if isinstance(task, str) else task
    spec = sized_task(spec, width, height)
    twin = registry.create(Kind.SIMULATOR, simulator)
    twin.load(spec.scene)
    observation = twin.render(spec.scene.cameras[0].name)
    close = getattr(twin, "close", None)
    if callable(close):
        close()
    generator = registry.create(Kind.VIDEO_GENERATOR, "scripted", generator_config or {})
    video, truth = generator.generate_with_truth(spec, observation, seed, num_frames, fps)
    return ScriptedCase(spec, observation, video, truth)


def track_errors(track: ObjectTrack, truth: GroundTruth, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-frame position error (m) and rotation error (rad) of ``track`` against the truth
    poses of object ``name`` (as shown in the frames)."""
    true = truth.object_poses[:, truth.object_names.index(name)]
    position = np.linalg.norm(track.poses_W[:, :3] - true[:, :3], axis=1)
    rotation = np.asarray(quat_angle(track.poses_W[:, 3:], true[:, 3:]), float)
    return position, rotation
