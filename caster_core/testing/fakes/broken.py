"""Deliberately broken fakes: each breaks exactly one contract check (see :data:`INTENDED_FAILURES`).

They exist so the contract suite can test itself: every broken fake must fail its check and
pass every other one. Each is an honest fake with one realistic bug.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration, SkillSegment
from caster_core.plugin import PluginSpec
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.testing.fakes.broken_planning import BROKEN_PLANNING_SPECS, PLANNING_INTENDED_FAILURES
from caster_core.testing.fakes.broken_policy import BROKEN_POLICY_SPECS, POLICY_INTENDED_FAILURES
from caster_core.testing.fakes.broken_skills import BROKEN_SKILL_SPECS, SKILL_INTENDED_FAILURES
from caster_core.testing.fakes.broken_transit import BROKEN_TRANSIT_SPECS, TRANSIT_INTENDED_FAILURES
from caster_core.testing.fakes.features import (
    FAKE_FEATURE_EXTRACTOR,
    FakeFeatureExtractor,
)
from caster_core.testing.fakes.perception import (
    FAKE_DEPTH_ESTIMATOR,
    FAKE_SEGMENTER,
    FAKE_TRACKER,
    FakeDepthEstimator,
    FakeSegmenter,
    FakeTracker,
)
from caster_core.testing.fakes.simulator import FAKE_SIMULATOR, FakeSimulator
from caster_core.testing.fakes.tasks import (
    FAKE_RELATION_PROPOSER,
    FAKE_TASK_SUITE,
    FAKE_TWIN_BUILDER,
    FakeRelationProposer,
    FakeTaskSuite,
    FakeTwinBuilder,
)
from caster_core.testing.fakes.temporal import FAKE_TEMPORAL_SEGMENTER, FakeTemporalSegmenter
from caster_core.testing.fakes.validator import FAKE_VALIDATOR, FakeValidator
from caster_core.types import (
    FeatureReference,
    ObjectTrack,
    Observation,
    Relation,
    RolloutBatch,
    Verdict,
    Video,
)

F = NDArray[np.float64]


def _broken(honest: PluginSpec, name: str, factory: type, summary: str) -> PluginSpec:
    return PluginSpec(
        kind=honest.kind, name=name, factory=factory, config=honest.config,
        capabilities=honest.capabilities, summary=f"Broken on purpose: {summary}",
    )


# --- validators -------------------------------------------------------------------------------


class BrokenNondeterministicValidator(FakeValidator):
    """Jitters the score with an unseeded random number."""

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        score, reasons = self._score(video)
        jitter = float(np.random.default_rng().uniform(0.001, 0.01))
        score = score + jitter if score < 0.5 else score - jitter
        return Verdict(score=score, passed=score >= self.config.threshold, reasons=reasons)


@dataclass(frozen=True)
class PercentVerdict:
    """A verdict-lookalike whose score is a percentage."""

    score: float
    passed: bool
    reasons: tuple[str, ...] = ()


class BrokenPercentValidator(FakeValidator):
    """Reports the score in percent (0-100) in its own verdict type."""

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> PercentVerdict:  # type: ignore[override]
        score, reasons = self._score(video)
        return PercentVerdict(score=100.0 * score, passed=score >= self.config.threshold, reasons=reasons)


BROKEN_NONDETERMINISTIC_VALIDATOR = _broken(
    FAKE_VALIDATOR, "broken_fake_validator_nondeterministic", BrokenNondeterministicValidator, "random jitter on the score.",
)
BROKEN_PERCENT_VALIDATOR = _broken(
    FAKE_VALIDATOR, "broken_fake_validator_percent", BrokenPercentValidator, "scores in percent, not in [0, 1].",
)


# --- perception -------------------------------------------------------------------------------


class BrokenFloat64DepthEstimator(FakeDepthEstimator):
    """Returns float64 depth."""

    def estimate(self, video: Video) -> NDArray[np.float64]:  # type: ignore[override]
        return super().estimate(video).astype(np.float64)


class BrokenBackgroundSegmenter(FakeSegmenter):
    """Looks unknown names up as id 0, so a missing object's mask is the background."""

    def segment(self, observation: Observation, objects: Mapping[str, str]) -> Mapping[str, NDArray[np.bool_]]:
        masks = dict(super().segment(observation, objects))
        if observation.segmentation is not None:
            labelled = set(observation.labels.values())
            masks.update({name: observation.segmentation == 0 for name in objects if name not in labelled})
        return masks


class BrokenOffsetTracker(FakeTracker):
    """Reports positions 20 cm too high (a camera-height mix-up)."""

    def track(self, video: Video, observation: Observation, task: TaskSpec) -> Mapping[str, ObjectTrack]:
        out = {}
        for name, track in super().track(video, observation, task).items():
            poses = np.array(track.poses_W)
            poses[:, 2] += 0.20
            out[name] = ObjectTrack(poses_W=poses, visibility=track.visibility, confidence=track.confidence)
        return out


class BrokenOverconfidentTracker(FakeTracker):
    """Reports full confidence on every frame, even while the target is lost."""

    def track(self, video: Video, observation: Observation, task: TaskSpec) -> Mapping[str, ObjectTrack]:
        return {
            name: ObjectTrack(poses_W=track.poses_W, visibility=track.visibility, confidence=np.ones(track.num_frames))
            for name, track in super().track(video, observation, task).items()
        }


BROKEN_FLOAT64_DEPTH_ESTIMATOR = _broken(
    FAKE_DEPTH_ESTIMATOR, "broken_fake_depth_float64", BrokenFloat64DepthEstimator, "float64 depth.",
)
BROKEN_BACKGROUND_SEGMENTER = _broken(
    FAKE_SEGMENTER, "broken_fake_segmenter_background", BrokenBackgroundSegmenter, "a missing object gets the background mask.",
)
BROKEN_OFFSET_TRACKER = _broken(
    FAKE_TRACKER, "broken_fake_tracker_offset", BrokenOffsetTracker, "positions 20 cm too high.",
)
BROKEN_OVERCONFIDENT_TRACKER = _broken(
    FAKE_TRACKER, "broken_fake_tracker_overconfident", BrokenOverconfidentTracker, "full confidence when lost.",
)


# --- features ---------------------------------------------------------------------------------


class BrokenLaggingFeatureExtractor(FakeFeatureExtractor):
    """Features lag the poses by one frame (an off-by-one in time)."""

    def features(self, object_poses: F, object_names: Sequence[str], reference: FeatureReference) -> F:
        current = super().features(object_poses, object_names, reference)
        return np.concatenate([current[:, :1], current[:, :-1]], axis=1)


BROKEN_LAGGING_FEATURE_EXTRACTOR = _broken(
    FAKE_FEATURE_EXTRACTOR, "broken_fake_features_lagging", BrokenLaggingFeatureExtractor, "features one frame late.",
)


# --- simulators -------------------------------------------------------------------------------


class BrokenRestoreSimulator(FakeSimulator):
    """restore puts back the tool and gripper but keeps the current object poses."""

    def restore(self, state: bytes) -> None:
        current = self._loaded()
        super().restore(state)
        self._state = replace(self._loaded(), scene=current.scene, positions=current.positions, quats=current.quats)


class BrokenChainedBatchSimulator(FakeSimulator):
    """Runs batch rows one after another without resetting: each row starts where the
    previous one ended (the state is put back afterwards)."""

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        start = self._loaded()
        rows = []
        try:
            for b in range(np.asarray(joint_targets).shape[0]):
                row = super().rollout(joint_targets[b:b + 1], gripper_targets[b:b + 1], fps)
                rows.append(row)
                if not row.unstable[0]:
                    self._state = replace(self._loaded(), tool=np.array(row.joint_positions[0, -1]))
        finally:
            self._state = start
        fields = ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin", "unstable")
        stacked = {f: np.concatenate([getattr(r, f) for r in rows]) for f in fields}
        return RolloutBatch(object_names=self.object_names, **stacked)


class BrokenLeakySimulator(FakeSimulator):
    """Keeps the tool where the first row of the last rollout left it."""

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        result = super().rollout(joint_targets, gripper_targets, fps)
        if not result.unstable[0]:
            self._state = replace(self._loaded(), tool=np.array(result.joint_positions[0, -1]))
        return result


class BrokenRaisingSimulator(FakeSimulator):
    """Raises on non-finite targets instead of flagging the row unstable."""

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        if not (np.isfinite(joint_targets).all() and np.isfinite(gripper_targets).all()):
            raise FloatingPointError("the simulation diverged")
        return super().rollout(joint_targets, gripper_targets, fps)


class BrokenForgetfulAdvanceSimulator(FakeSimulator):
    """advance reports the trajectory but puts the start state back, as rollout does."""

    def advance(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        start = self._loaded()
        try:
            return super().advance(joint_targets, gripper_targets, fps)
        finally:
            self._state = start


class BrokenRaisingAdvanceSimulator(FakeSimulator):
    """advance raises on non-finite targets instead of flagging them unstable."""

    def advance(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        if not (np.isfinite(joint_targets).all() and np.isfinite(gripper_targets).all()):
            raise FloatingPointError("the simulation diverged")
        return super().advance(joint_targets, gripper_targets, fps)


BROKEN_RESTORE_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_restore", BrokenRestoreSimulator, "restore keeps the current object poses.",
)
BROKEN_CHAINED_BATCH_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_chained_batch", BrokenChainedBatchSimulator, "batch rows start where the previous row ended.",
)
BROKEN_LEAKY_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_leaky", BrokenLeakySimulator, "rollout moves the tool for good.",
)
BROKEN_RAISING_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_raising", BrokenRaisingSimulator, "raises on non-finite targets.",
)
BROKEN_FORGETFUL_ADVANCE_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_forgetful_advance", BrokenForgetfulAdvanceSimulator, "advance does not keep its end state.",
)
BROKEN_RAISING_ADVANCE_SIMULATOR = _broken(
    FAKE_SIMULATOR, "broken_fake_simulator_raising_advance", BrokenRaisingAdvanceSimulator, "advance raises on non-finite targets.",
)


# --- tasks, relations, twins ------------------------------------------------------------------


class BrokenKeyErrorTaskSuite(FakeTaskSuite):
    """An unknown task name surfaces as a bare KeyError."""

    def load(self, name: str) -> TaskSpec:
        return self._TASKS[name]()


class BrokenTableRelationProposer(FakeRelationProposer):
    """Relates targets to "table", which is not an object of the scene."""

    def propose(self, task: TaskSpec) -> tuple[Relation, ...]:
        return tuple(Relation(r.target, "table", r.dimensions) for r in super().propose(task))


class BrokenCameraFrameTwinBuilder(FakeTwinBuilder):
    """Places objects in the camera frame (forgets X_WC)."""

    def build(self, observation: Observation, masks: Mapping[str, NDArray[np.bool_]]) -> SceneSpec:
        in_camera = Observation(
            rgb=observation.rgb, depth=observation.depth, intrinsics=observation.intrinsics, X_WC=np.eye(4),
            segmentation=observation.segmentation, labels=observation.labels,
        )
        return super().build(in_camera, masks)


BROKEN_KEYERROR_TASK_SUITE = _broken(
    FAKE_TASK_SUITE, "broken_fake_tasks_keyerror", BrokenKeyErrorTaskSuite, "KeyError for unknown names.",
)
BROKEN_TABLE_RELATION_PROPOSER = _broken(
    FAKE_RELATION_PROPOSER, "broken_fake_relations_table", BrokenTableRelationProposer, "relations to a non-object.",
)
BROKEN_CAMERA_FRAME_TWIN_BUILDER = _broken(
    FAKE_TWIN_BUILDER, "broken_fake_twin_camera_frame", BrokenCameraFrameTwinBuilder, "objects placed in the camera frame.",
)


# --- temporal segmenters ---------------------------------------------------------------------


class BrokenOverlappingTemporalSegmenter(FakeTemporalSegmenter):
    """Ends each segment one frame into the next (an inclusive end)."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        segments = super().segment(demo, objects)
        return tuple(replace(s, end=min(s.end + 1, demo.num_frames)) for s in segments)


class BrokenNondeterministicTemporalSegmenter(FakeTemporalSegmenter):
    """Moves every cut between two segments by an unseeded random 0.05-0.4 s."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        segments = super().segment(demo, objects)
        rng = np.random.default_rng()
        cuts = {s.end for s in segments if s.end < demo.num_frames} & {s.start for s in segments}
        moved = {cut: cut + max(1, round(float(rng.uniform(0.05, 0.4)) * demo.fps)) for cut in cuts}
        return tuple(replace(s, start=moved.get(s.start, s.start), end=moved.get(s.end, s.end)) for s in segments)


class BrokenStrideTemporalSegmenter(FakeTemporalSegmenter):
    """Reports the cuts as positions in the camera stream, not as clock frames."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        camera = demo.cameras[0]

        def position(frame: int) -> int:
            return camera.nearest(frame - 1) + 1 if frame >= demo.num_frames else camera.nearest(frame)

        return tuple(replace(s, start=position(s.start), end=position(s.end)) for s in super().segment(demo, objects))


class BrokenFirstPickTemporalSegmenter(FakeTemporalSegmenter):
    """Stops at the first release: a demonstration is taken to hold one pick and place."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        first = super().segment(demo, objects)[:2]
        return first[:-1] + tuple(replace(s, end=demo.num_frames) for s in first[-1:])


class BrokenReachTemporalSegmenter(FakeTemporalSegmenter):
    """Without a grasp, calls the whole demonstration a pick of the object the TCP came nearest."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        segments = super().segment(demo, objects)
        movable = {o.name: np.asarray(o.pose[:3], float) for o in demo.task.scene.objects if o.name in objects and not o.fixed}
        if segments or not movable:
            return segments
        lowest = demo.ee_poses[int(np.argmin(demo.ee_poses[:, 2])), :3]
        name = min(sorted(movable), key=lambda n: float(np.linalg.norm(movable[n] - lowest)))
        return (SkillSegment("pick", 0, demo.num_frames, (name,), name),)


class BrokenSceneNamesTemporalSegmenter(FakeTemporalSegmenter):
    """Names entities from the task's scene, not from the objects it was given."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        return super().segment(demo, demo.task.object_descriptions())


BROKEN_OVERLAPPING_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_overlapping", BrokenOverlappingTemporalSegmenter, "segments overlap by a frame.",
)
BROKEN_NONDETERMINISTIC_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_nondeterministic", BrokenNondeterministicTemporalSegmenter, "random cuts.",
)
BROKEN_STRIDE_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_stride", BrokenStrideTemporalSegmenter, "camera positions as clock frames.",
)
BROKEN_FIRST_PICK_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_first_pick", BrokenFirstPickTemporalSegmenter, "only the first pick and place.",
)
BROKEN_REACH_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_reach", BrokenReachTemporalSegmenter, "a pick without a grasp.",
)
BROKEN_SCENE_NAMES_TEMPORAL_SEGMENTER = _broken(
    FAKE_TEMPORAL_SEGMENTER, "broken_fake_temporal_scene_names", BrokenSceneNamesTemporalSegmenter, "names objects it was not given.",
)


INTENDED_FAILURES: dict[str, str] = {
    BROKEN_NONDETERMINISTIC_VALIDATOR.name: "validator.deterministic",
    BROKEN_PERCENT_VALIDATOR.name: "validator.returns_verdict_in_range",
    BROKEN_FLOAT64_DEPTH_ESTIMATOR.name: "depth_estimator.returns_float32_depth",
    BROKEN_BACKGROUND_SEGMENTER.name: "segmenter.missing_object_gives_empty_mask",
    BROKEN_OFFSET_TRACKER.name: "tracker.recovers_synthetic_motion",
    BROKEN_OVERCONFIDENT_TRACKER.name: "tracker.lost_target_lowers_confidence",
    BROKEN_LAGGING_FEATURE_EXTRACTOR.name: "feature_extractor.reference_has_zero_cost",
    BROKEN_RESTORE_SIMULATOR.name: "simulator.snapshot_restore_reproduces_rollout",
    BROKEN_CHAINED_BATCH_SIMULATOR.name: "simulator.batched_equals_sequential",
    BROKEN_LEAKY_SIMULATOR.name: "simulator.rollout_leaves_state_unchanged",
    BROKEN_RAISING_SIMULATOR.name: "simulator.unstable_flagged_not_raised",
    BROKEN_FORGETFUL_ADVANCE_SIMULATOR.name: "simulator.advance_in_pieces_equals_one_rollout",
    BROKEN_RAISING_ADVANCE_SIMULATOR.name: "simulator.unstable_advance_leaves_state",
    BROKEN_KEYERROR_TASK_SUITE.name: "task_suite.unknown_name_is_a_clear_error",
    BROKEN_TABLE_RELATION_PROPOSER.name: "relation_proposer.relations_name_task_objects",
    BROKEN_CAMERA_FRAME_TWIN_BUILDER.name: "twin_builder.places_objects_where_seen",
    **SKILL_INTENDED_FAILURES,
    **PLANNING_INTENDED_FAILURES,
    **TRANSIT_INTENDED_FAILURES,
    **POLICY_INTENDED_FAILURES,
    BROKEN_OVERLAPPING_TEMPORAL_SEGMENTER.name: "temporal_segmenter.segments_well_formed",
    BROKEN_NONDETERMINISTIC_TEMPORAL_SEGMENTER.name: "temporal_segmenter.deterministic",
    BROKEN_STRIDE_TEMPORAL_SEGMENTER.name: "temporal_segmenter.boundaries_near_truth",
    BROKEN_FIRST_PICK_TEMPORAL_SEGMENTER.name: "temporal_segmenter.skills_match_truth",
    BROKEN_REACH_TEMPORAL_SEGMENTER.name: "temporal_segmenter.no_grasp_gives_no_segments",
    BROKEN_SCENE_NAMES_TEMPORAL_SEGMENTER.name: "temporal_segmenter.entities_among_given_objects",
}
"""Broken fake's spec name -> the one check it must fail."""

BROKEN_SPECS: tuple[PluginSpec, ...] = tuple(
    spec for spec in globals().copy().values() if isinstance(spec, PluginSpec) and spec.name in INTENDED_FAILURES
) + BROKEN_SKILL_SPECS + BROKEN_PLANNING_SPECS + BROKEN_TRANSIT_SPECS + BROKEN_POLICY_SPECS
"""Every broken fake's spec."""
