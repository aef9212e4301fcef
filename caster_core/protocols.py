"""The interfaces plugins implement: plain ``typing.Protocol`` classes, no inheritance needed.

Conventions (DESIGN.md section 2): SI units; the world frame ``W`` is the robot base frame with
z up; ``X_AB`` is the pose of frame B in frame A; poses over time are ``(..., 7)`` =
``[x, y, z, qw, qx, qy, qz]``; images ``uint8 (H, W, 3)``; depth ``float32 (H, W)`` metres.
Shape letters: ``B`` batch, ``T`` time, ``M`` objects, ``J`` joints, ``K`` videos, ``D``
decision-vector size.

A plugin's constructor takes only its validated config (a :class:`~caster_core.specs.PluginConfig`);
everything else arrives through method arguments. Every stochastic method takes a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration, Recording, SkillSegment
from caster_core.planning import PlanningProblem, Skeleton
from caster_core.policy import PolicyObservation, PolicyStep
from caster_core.skill_planning import Plan, SkillLibrary, SkillScene
from caster_core.skills import SkillExample, SkillQuery
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.transit import TransitPath, TransitRequest
from caster_core.types import (
    Bounds,
    Evaluation,
    FeatureReference,
    GroundTruth,
    ObjectTrack,
    Observation,
    OptResult,
    Relation,
    RolloutBatch,
    Verdict,
    Video,
)

T = TypeVar("T")
R = TypeVar("R")


@runtime_checkable
class VideoGenerator(Protocol):
    """Imagines the task being done in the observed scene."""

    def generate(
        self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float
    ) -> Video:
        """One video of ``num_frames`` frames at ``fps``, the same size as ``observation.rgb``,
        whose first frame shows the observed scene. Same arguments -> same video."""
        ...


@runtime_checkable
class GroundTruthVideoGenerator(Protocol):
    """Optional capability ``ground_truth`` of a VideoGenerator (a separate protocol, so that
    generators without it still satisfy :class:`VideoGenerator`): synthetic generators that
    know what happens in their videos."""

    def generate_with_truth(
        self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float
    ) -> tuple[Video, GroundTruth]:
        """The video :meth:`VideoGenerator.generate` returns for these arguments and what
        really happens in it (object and hand poses in ``W``, per-frame error flags, knobs,
        whether it is a wrong-goal video). The truth is for evaluation only: it is never inside
        the Video; the runner saves it as ``video_generator/<item>.truth.npz`` (+
        ``.truth.json``) and passes only the Video on."""
        ...


@runtime_checkable
class Validator(Protocol):
    """Judges whether a video shows the task done."""

    def validate(self, video: Video, task: TaskSpec, observation: Observation) -> Verdict:
        """A score in [0, 1] with reasons; ``passed`` applies the validator's own threshold.

        ``observation`` is the picture the video was generated from (segmented when the
        pipeline has a segmenter): validators that compare the video with the scene or track
        its objects need it; others may ignore it."""
        ...


@runtime_checkable
class DepthEstimator(Protocol):
    """Estimates per-frame depth of a video."""

    def estimate(self, video: Video) -> NDArray[np.float32]:
        """Depth ``float32 (T, H, W)``, 0 where unknown. May be relative (up to an affine map);
        the tracker aligns it to the observed depth over the static background."""
        ...


@runtime_checkable
class Segmenter(Protocol):
    """Finds the named objects in the observation."""

    def segment(self, observation: Observation, objects: Mapping[str, str]) -> Mapping[str, NDArray[np.bool_]]:
        """First-frame masks ``bool (H, W)`` for each object of ``objects`` (name -> what it
        looks like in words, the task's ``descriptions``; the name itself where the task has
        none); a missing object maps to an all-false mask."""
        ...


@runtime_checkable
class Tracker(Protocol):
    """Recovers the 6-DoF motion of the task's objects from a video."""

    def track(self, video: Video, observation: Observation, task: TaskSpec) -> Mapping[str, ObjectTrack]:
        """Per object name its track in ``W`` on the video clock (``T`` = ``video.num_frames``),
        with visibility and confidence per frame. Lost tracking lowers confidence; it does not
        raise."""
        ...


@runtime_checkable
class FeatureExtractor(Protocol):
    """Turns object motion into the features the optimizer matches.

    The optimizer stage compares a rollout's features with the reference by the weighted
    per-frame Euclidean distance ``sum_t w_t ||f_t - ref_t||_2 / sum_t w_t``: lay features out
    in units where that distance means something. Optional capability ``single_video``: the
    extractor follows one video, so the optimizer stage fits it once per run on that run's
    video alone."""

    def fit(self, tracks: Sequence[Mapping[str, ObjectTrack]], task: TaskSpec) -> FeatureReference:
        """The reference ``(T, k)`` and weights ``(T,)`` from the tracks of ``K`` videos."""
        ...

    def features(
        self, object_poses: NDArray[np.float64], object_names: Sequence[str], reference: FeatureReference
    ) -> NDArray[np.float64]:
        """Features ``(B, T, k)`` of object poses ``(B, T, M, 7)`` in ``W``, laid out like
        ``reference.reference``."""
        ...


@runtime_checkable
class Simulator(Protocol):
    """A physics twin of the scene. Stateful: ``load`` builds it, ``snapshot``/``restore`` save
    and put back its full physical state."""

    @property
    def object_names(self) -> tuple[str, ...]:
        """The ``M`` movable objects, in the order rollouts report them."""
        ...

    @property
    def num_joints(self) -> int:
        """``J``, the arm's joint count; gripper commands are separate."""
        ...

    def load(self, scene: SceneSpec) -> None:
        """Build the twin from ``scene``; resets state to the scene's initial poses."""
        ...

    def snapshot(self) -> bytes:
        """The complete physical state, restorable with :meth:`restore`."""
        ...

    def restore(self, state: bytes) -> None:
        """Put back a state from :meth:`snapshot`; the next rollout is then identical."""
        ...

    def rollout(
        self, joint_targets: NDArray[np.float64], gripper_targets: NDArray[np.float64], fps: float
    ) -> RolloutBatch:
        """Run ``B`` trajectories from the current state (which is left unchanged).

        ``joint_targets`` ``(B, T, J)`` rad and ``gripper_targets`` ``(B, T)`` in [0, 1]
        (0 open, 1 closed) are held over each frame of the video clock at ``fps``. A candidate
        that diverges is flagged in ``unstable``, never raised.
        """
        ...

    def render(self, camera: str) -> Observation:
        """Optional (capability ``render``): RGB, depth and segmentation from a named camera."""
        ...


@runtime_checkable
class Problem(Protocol):
    """What an optimizer sees: a box-bounded vector, a batched cost and constraint violations."""

    @property
    def dimension(self) -> int:
        """``D``."""
        ...

    @property
    def bounds(self) -> Bounds:
        """Box bounds ``(D,)``; candidates outside them are never evaluated."""
        ...

    def evaluate(self, candidates: NDArray[np.float64]) -> Evaluation:
        """Costs ``(B,)`` and violations ``(B, C)`` of candidates ``(B, D)``."""
        ...


@runtime_checkable
class Optimizer(Protocol):
    """Minimizes a :class:`Problem`; never sees a simulator."""

    def minimize(self, problem: Problem, init: NDArray[np.float64], seed: int) -> OptResult:
        """Search from the initial guess ``init`` ``(D,)``, which must lie inside the bounds
        (otherwise, or when it is not finite or of the wrong shape, raise ``ValueError``).
        Ranking follows :mod:`caster_core.ranking`: any feasible candidate ahead of every
        infeasible one, feasible by cost, infeasible by total violation. Never evaluates a
        point outside the bounds. Same problem, init and seed -> bit-identical result."""
        ...


@runtime_checkable
class TwinBuilder(Protocol):
    """Builds a twin scene from what the robot sees."""

    def build(self, observation: Observation, masks: Mapping[str, NDArray[np.bool_]]) -> SceneSpec:
        """A scene whose objects match the masked regions of the observation, in ``W``."""
        ...


@runtime_checkable
class RelationProposer(Protocol):
    """Says which relations between objects matter for a task."""

    def propose(self, task: TaskSpec) -> tuple[Relation, ...]:
        """Relations (target, context, dimensions) over the task's objects."""
        ...


@runtime_checkable
class TaskSuite(Protocol):
    """A named collection of tasks that others can pip-install.

    Optional capability ``reference`` (declared in the suite's ``PluginSpec.capabilities``):
    a method ``reference(name) -> (joint_targets, gripper_targets)`` giving a trajectory that
    makes the task succeed in a physics twin: joint targets ``(T, J)`` (rad, the scene robot's
    arm joints) and gripper targets ``(T,)`` in [0, 1] (0 = open, 1 = closed), one row per
    frame of the task's clock (``T = task.clock.num_frames`` at ``task.clock.fps``).
    ``caster tasks verify`` runs it and checks the task's success predicate.
    """

    def names(self) -> tuple[str, ...]:
        """The task names, sorted."""
        ...

    def load(self, name: str) -> TaskSpec:
        """The task with that name."""
        ...


@runtime_checkable
class Executor(Protocol):
    """Runs independent work items, possibly in parallel."""

    @property
    def max_workers(self) -> int:
        """How many items may run at once."""
        ...

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        """``[fn(item) for item in items]`` in order. ``fn`` and items must pickle for
        process-based executors; the first exception raised by ``fn`` propagates."""
        ...


@runtime_checkable
class RecordingSimulator(Protocol):
    """Optional capability ``record`` of a Simulator: one rollout with what a teleoperation
    logs (torques, gripper width, camera frames)."""

    def record(
        self, joint_targets: NDArray[np.float64], gripper_targets: NDArray[np.float64], fps: float,
        cameras: Sequence[str], stride: int,
    ) -> Recording:
        """Roll out one trajectory (``(T, J)`` rad, ``(T,)`` in [0, 1]) from the current state,
        as :meth:`Simulator.rollout` would, and record every ``stride``-th frame (frame 0
        first) from each named scene camera."""
        ...


@runtime_checkable
class ClosedLoopSimulator(Protocol):
    """Optional capability ``closed_loop`` of a Simulator: advance the twin itself, for
    closed-loop control (:mod:`caster_core.closed_loop`)."""

    def advance(self, joint_targets: NDArray[np.float64], gripper_targets: NDArray[np.float64], fps: float) -> RolloutBatch:
        """Run one trajectory (``(T, J)`` rad, ``(T,)`` in [0, 1]) from the current state as
        :meth:`Simulator.rollout` would, and keep its end: afterwards the state (``snapshot``,
        ``render``, the next ``rollout`` or ``advance``) is the one after the last frame.
        Returns the frames as a one-row :class:`RolloutBatch`. Frames are counted on the clock
        that starts at ``load`` (time 0), so advancing by ``T1`` then ``T2`` frames gives the
        poses and joints of one rollout of ``T1 + T2`` frames (its contact-force peaks and
        joint-limit margins, aggregates over the pieces, within a stated tolerance). An
        unstable piece is flagged in ``unstable``, never raised, and leaves the state as it
        was."""
        ...


@runtime_checkable
class Domain(Protocol):
    """A family of layouts of one kind of scene with goals in it, and a scripted
    teleoperator that demonstrates them (the long-horizon skill domains).

    Optional: ``trial_goal(seed, variant) -> str``, the bench goal of a layout (default: its
    demonstration goal), and ``symbols(task, poses_W) -> SymbolicDomain``, the domain's
    hand-written operators with the facts that hold for entity poses ``poses_W`` (name ->
    ``X_WO`` ``(4, 4)``), for symbolic planners (:class:`caster_core.planning.SymbolicDomain`)."""

    def variants(self) -> tuple[str, ...]:
        """The layout families the domain generates (the first is the default)."""
        ...

    def goals(self, seed: int, variant: str) -> tuple[str, ...]:
        """The goals that layout ``seed`` of ``variant`` admits, in words such as
        ``hang(mug_short, peg_low_0)``."""
        ...

    def task(self, seed: int, variant: str, goal: str) -> TaskSpec:
        """Layout ``seed`` of ``variant`` (the same seed and variant give the same scene) with
        the success predicate of ``goal``."""
        ...

    def demonstration_goal(self, seed: int, variant: str | None = None) -> str:
        """The goal the demonstration of seed ``seed`` shows in ``variant`` (None: the first,
        the default); one of ``goals(seed, variant)``. Variants whose layouts hold other
        objects (more of them for a long horizon) may demonstrate other goals."""
        ...

    def script(self, task: TaskSpec, goal: str) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[SkillSegment, ...]]:
        """A scripted teleoperation of ``goal`` in ``task``'s scene: joint targets ``(T, J)``
        rad and gripper targets ``(T,)`` on the task clock, and the skills it performs (the
        script's own boundaries: truth for scoring temporal segmenters)."""
        ...


@runtime_checkable
class TemporalSegmenter(Protocol):
    """Cuts a demonstration into skills."""

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        """The skills of ``demo`` in time order, not overlapping, each within the clock, its
        entities among ``objects`` (name -> description, the task's descriptions)."""
        ...


@runtime_checkable
class SkillSampler(Protocol):
    """Samples a skill's actions from its entities' point cloud (in the anchor frame).

    Stateful: :meth:`fit` or :meth:`load` gives it its skills; :meth:`save` writes them."""

    def fit(self, examples: Sequence[SkillExample], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        """Learn every skill of ``examples`` (grouped by ``skill``); checkpoints go to
        ``folder``, and a fit of the same examples and config resumes from them. Same
        examples, config and seed -> the same model."""
        ...

    def skills(self) -> tuple[str, ...]:
        """The skill keys it can sample, sorted."""
        ...

    def sample(self, query: SkillQuery, num_samples: int, seed: int) -> NDArray[np.float64]:
        """``(num_samples, H, 10)`` action rows in the anchor frame; same query and seed ->
        the same samples. An unknown skill is a :class:`~caster_core.errors.BadInputError`."""
        ...

    def save(self, path: Path) -> None:
        """Write the learned skills to ``path`` (a file)."""
        ...

    def load(self, path: Path) -> None:
        """Read skills written by :meth:`save` (by an instance of the same config)."""
        ...


@runtime_checkable
class EffectModel(Protocol):
    """Predicts a skill's effect: each entity's rigid motion, from the entities' points.

    Stateful like :class:`SkillSampler` (``fit``, ``skills``, ``save``, ``load`` alike)."""

    def fit(self, examples: Sequence[SkillExample], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        ...

    def skills(self) -> tuple[str, ...]:
        ...

    def predict(self, query: SkillQuery, num_samples: int, seed: int) -> NDArray[np.float64]:
        """``(num_samples, E, 9)`` effect rows (the entities in the skill's order) in the
        anchor frame; same query and seed -> the same prediction."""
        ...

    def save(self, path: Path) -> None:
        ...

    def load(self, path: Path) -> None:
        ...


@runtime_checkable
class SkeletonProposer(Protocol):
    """Proposes skill skeletons for a goal (:mod:`caster_core.planning`)."""

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        """Up to ``limit`` (>= 1) skeletons for ``problem``, best first: each a tuple of the
        problem's skill calls that contains, for every goal atom ``verb(X, T)``, a call on
        ``(X, T)`` (any anchor but ``X`` for ``T = ?``); none starting with any of
        ``failed_prefixes`` (what a planner could not instantiate), none twice. The same
        arguments give the same skeletons."""
        ...


@runtime_checkable
class TransitPlanner(Protocol):
    """Plans collision-free arm moves between skills (:mod:`caster_core.transit`)."""

    def plan(self, requests: Sequence[TransitRequest], seed: int) -> tuple[TransitPath | None, ...]:
        """One answer per request, in order: a path whose every row and every joint-linear segment is free in the request's world (CollisionWorld.path_free), within the robot's joint limits, first row q_from, last q_to, times respecting the joint velocity limits; None where none was found. Same arguments, same answers."""
        ...


@runtime_checkable
class Planner(Protocol):
    """Plans a goal with learned skills (:mod:`caster_core.skill_planning`)."""

    def plan(self, problem: PlanningProblem, scene: SkillScene, library: SkillLibrary, proposer: SkeletonProposer,
             transit: TransitPlanner, seed: int) -> Plan:
        """A :class:`~caster_core.skill_planning.Plan` for ``problem`` (its calls those of
        ``library.grounding``) from ``scene``'s start, the skeletons asked of ``proposer``
        (failed prefixes passed back), transits from ``transit``: every step one of the
        problem's calls, together a skeleton the proposer gave, each step's joint path within
        the limits; no steps where none was found, with the reason; the search tree with
        the solution's node ids. The same arguments give the same plan."""
        ...


@runtime_checkable
class Policy(Protocol):
    """A closed-loop policy (:mod:`caster_core.policy`): learned from demonstrations, it maps
    each control step's point cloud to the TCP targets of the next frames.

    Stateful: :meth:`fit` or :meth:`load` gives it its model, :meth:`save` writes it,
    :meth:`reset` starts an episode. Optional: ``cloud_settings``, the
    :class:`~caster_core.policy.CloudSettings` its clouds are built with (the closed-loop
    runner builds the same; default ``CloudSettings()``)."""

    def fit(self, demos: Sequence[Demonstration], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        """Learn from ``demos`` (their camera frames and commanded TCP and gripper,
        :func:`caster_core.policy.demo_observations`); checkpoints go to ``folder``, and a fit
        of the same demonstrations and config resumes from them. Same demonstrations, config
        and seed -> the same model."""
        ...

    def save(self, path: Path) -> None:
        """Write the learned model to ``path`` (a file)."""
        ...

    def load(self, path: Path) -> None:
        """Read a model written by :meth:`save` (by an instance of the same config)."""
        ...

    def reset(self, task_prompt: str, seed: int, skills: Sequence[str] = ()) -> None:
        """Start an episode of the task described by ``task_prompt``; ``seed`` seeds every
        draw of the episode. ``skills``: the learned skill keys to run in this order, for
        policies made of skills (others ignore it)."""
        ...

    def act(self, observation: PolicyObservation) -> PolicyStep:
        """The targets of the next frames for ``observation``. The same reset and the same
        observations in the same order give the same steps. Acting before fit or load, or on
        an empty cloud, is a :class:`~caster_core.errors.BadInputError`."""
        ...


PROTOCOLS: dict[str, type[Any]] = {
    "video_generator": VideoGenerator,
    "validator": Validator,
    "depth_estimator": DepthEstimator,
    "segmenter": Segmenter,
    "tracker": Tracker,
    "feature_extractor": FeatureExtractor,
    "simulator": Simulator,
    "optimizer": Optimizer,
    "twin_builder": TwinBuilder,
    "relation_proposer": RelationProposer,
    "task_suite": TaskSuite,
    "executor": Executor,
    "domain": Domain,
    "temporal_segmenter": TemporalSegmenter,
    "skill_sampler": SkillSampler,
    "effect_model": EffectModel,
    "skeleton_proposer": SkeletonProposer,
    "transit_planner": TransitPlanner,
    "planner": Planner,
    "policy": Policy,
}
"""Protocol per plugin kind."""
