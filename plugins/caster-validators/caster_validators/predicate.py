"""The ``predicate`` Validator: the task's own success predicate, read on the motion tracked in
the video (a kinematic replay: no physics).

1. A Tracker plugin (``rigid_flow`` by default, built through the registry) tracks the task's
   objects in the video from the observation's first-frame masks.
2. The scene's objects take their initial poses (hinges at their initial angles); each tracked
   object follows its track, holding its last trusted pose through frames whose confidence is
   below ``min_confidence``. Particle groups move by :mod:`caster_validators.pouring`; where
   the video shows them in the judging window, they are placed where they are seen
   (:mod:`caster_validators.particles_seen`): a hand that hides the vessel's tilt does not
   hide the water in the bowl.
3. The predicate, its tolerances widened by ``slack_m`` and ``slack_deg``
   (:mod:`caster_validators.slack`), is judged on copies of that motion held still from each frame of the last
   ``window_s`` seconds on (one row per frame, judged as a batch); contact forces are unknown
   in a video and read as 0, so ``max_force`` parts always hold. The score is the share of rows
   at which the predicate holds: a correct video scores 1, a wrong-goal one 0, and a video
   whose track flickers across the goal's boundary at the end lands in between.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from caster_core import trackmemo
from caster_core.errors import BadInputError, CasterError
from caster_core.geometry import matrix_to_pose
from caster_core.plugin import Kind
from caster_core.predicates import evaluate
from caster_core.registry import Registry
from caster_core.scene import initial_poses
from caster_core.specs import TaskSpec
from caster_core.types import ObjectTrack, Observation, Verdict, Video
from caster_validators.particles_seen import place_seen, see_particles
from caster_validators.pouring import pour_particles
from caster_validators.slack import loosen
from caster_validators.specs import PredicateConfig

F = NDArray[np.float64]

__all__ = ["PredicateValidator", "held_poses", "replay_poses"]


def held_poses(track: ObjectTrack, start_pose: F, min_confidence: float) -> F:
    """Poses ``(T, 7)`` of ``track`` where its confidence is at least ``min_confidence``; other
    frames repeat the last trusted pose (``start_pose`` ``(7,)`` before the first)."""
    poses = np.array(track.poses_W, dtype=np.float64, copy=True)
    trusted = np.asarray(track.confidence, float) >= min_confidence
    last = np.asarray(start_pose, float)
    for t in range(poses.shape[0]):
        if trusted[t]:
            last = poses[t]
        else:
            poses[t] = last
    return poses


def replay_poses(task: TaskSpec, tracks: Mapping[str, ObjectTrack], num_frames: int, min_confidence: float,
                 spill_tilt_rad: float) -> tuple[tuple[str, ...], F]:
    """Object names and poses ``(T, M, 7)`` in ``W`` of the kinematic replay (module docstring,
    steps 2 and 3)."""
    names = task.scene.object_names()
    start = initial_poses(task.scene)
    poses = np.repeat(np.stack([matrix_to_pose(start[name]) for name in names])[None], num_frames, axis=0)
    for m, name in enumerate(names):
        if name in tracks:
            track = tracks[name]
            if track.num_frames != num_frames:
                raise CasterError(f"the tracker returned {track.num_frames} poses of '{name}' for a video of {num_frames} frames")
            poses[:, m] = held_poses(track, poses[0, m], min_confidence)
    return names, pour_particles(task, names, poses, spill_tilt_rad)


def held_from(poses: F, frames: Sequence[int]) -> F:
    """Rows ``(len(frames), T, M, 7)``: row ``i`` is ``poses`` ``(T, M, 7)`` with every frame
    after ``frames[i]`` replaced by that frame."""
    T = poses.shape[0]
    index = np.minimum(np.arange(T)[None, :], np.asarray(frames)[:, None])
    return poses[index]


class PredicateValidator:
    """Scores a video by the share of its last ``window_s`` seconds at which the task's success
    predicate holds on the tracked motion (module docstring). Deterministic when the tracker is."""

    def __init__(self, config: PredicateConfig) -> None:
        self.config = config
        registry = Registry.discover()
        self._tracker = registry.create(Kind.TRACKER, config.tracker, config.tracker_config)
        self._tracker_config = registry.get(Kind.TRACKER, config.tracker).config.model_validate(config.tracker_config)

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        if task.success is None:
            raise BadInputError(
                f"validator 'predicate': task '{task.name}' has no success predicate",
                "give the task a `success:` predicate (docs/tasks.md), or use another validator",
            )
        # through the memo: the pipeline's tracker stage asks again for the videos kept
        tracks = trackmemo.track(self._tracker, self.config.tracker, self._tracker_config, video, observation, task)
        return self.judge(tracks, task, video.num_frames, video.fps, video=video, observation=observation)

    def judge(self, tracks: Mapping[str, ObjectTrack], task: TaskSpec, num_frames: int, fps: float,
              video: Video | None = None, observation: Observation | None = None) -> Verdict:
        """The verdict on object tracks (name -> track of ``num_frames`` frames at ``fps``):
        steps 2 and 3 of the module docstring; with the ``video`` and its ``observation``, the
        particles seen in the judging window override the pouring rule (``see_particles``).
        :meth:`validate` calls it on the tracker's output; benchmarks call it on true tracks
        to separate tracking errors from the rule's."""
        names, poses = replay_poses(task, tracks, num_frames, self.config.min_confidence,
                                    math.radians(self.config.spill_tilt_deg))
        seen_reasons: list[str] = []
        if self.config.see_particles and video is not None and observation is not None and task.scene.particles:
            seen = see_particles(video, task, observation, names, poses, range(num_frames - self._window(num_frames, fps), num_frames))
            poses = place_seen(task, names, poses, seen)
            for item in seen:
                means = {c: float(np.nanmean(v)) for c, v in item.shares.items() if np.isfinite(v).any()}
                if means:
                    where = ", ".join(f"{share:.0%} in '{c}'" for c, share in sorted(means.items(), key=lambda kv: -kv[1]))
                    seen_reasons.append(f"'{item.group}' seen in the last frames: {where}")
        score, reasons = self.score_motion(task, names, poses, fps)
        reasons.extend(seen_reasons)
        passed = score >= self.config.threshold
        for name, track in sorted(tracks.items()):
            reasons.append(f"'{name}' tracked in {float(np.mean(track.visibility)):.0%} of frames, "
                           f"mean confidence {float(np.mean(track.confidence)):.2f}")
        reasons.append(f"score {score:.3f} {'>=' if passed else '<'} threshold {self.config.threshold}")
        return Verdict(score=float(score), passed=bool(passed), reasons=tuple(reasons))

    def _window(self, num_frames: int, fps: float) -> int:
        """Frames in the judging window (the last ``window_s`` seconds, at least one)."""
        return max(1, min(num_frames, round(self.config.window_s * fps) + 1))

    def score_motion(self, task: TaskSpec, object_names: Sequence[str], poses: NDArray[np.float64],
                     fps: float) -> tuple[float, list[str]]:
        """Step 3 of the module docstring on the motion of every object, poses ``(T, M, 7)``
        in ``W`` of ``object_names``: the score and its reasons. Benchmarks call it on true
        poses, particles included, to judge the rule without tracking or the pouring model."""
        if task.success is None:
            raise BadInputError(f"validator 'predicate': task '{task.name}' has no success predicate",
                                "give the task a `success:` predicate (docs/tasks.md)")
        T = poses.shape[0]
        window = self._window(T, fps)
        predicate = loosen(task.success, self.config.slack_m, self.config.slack_deg)
        rows = held_from(poses, range(T - window, T))
        report = evaluate(predicate, task, object_names, rows, np.zeros((window, len(object_names))))
        held = int(report.passed.sum())
        reasons = [f"the success predicate holds at {held} of the last {window} frames"]
        if not report.passed[-1]:
            reasons.append(f"at the last frame: {report.explain(window - 1)}")
        return held / window, reasons
