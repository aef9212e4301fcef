"""The pipeline runner: builds each configured stage's plugin and runs the stages in order,
writing everything to a run directory.

Run directory::

    spec.yaml            the resolved spec (defaults filled, paths absolute)
    task.yaml            the resolved task
    manifest.json        plugins (name, distribution, version), seed, core version, stage status,
                         environment (engine versions, CPU, threads, MUJOCO_GL; :mod:`caster_core.environment`)
    observation.npz/png  what the robot sees (``observation`` stage)
    <stage>/             each stage's artifacts, one item per video seed (seed_000, ...), with
                         ``<item>.record.json`` cache records (see :mod:`.rundir`)
    summary.json         counts, verdicts, kept videos, per-stage timings
    answers/             every language-model answer a plugin got, by request hash (:mod:`caster_core.chat`)

Items are cached by a content hash of their inputs, so ``resume=True`` reads back what finished
and computes the rest; downstream stages always read the saved artifacts, so a resumed run gives
the same result as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import platform
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

import caster_core
from caster_core import trackmemo
from caster_core.chat import answers_in
from caster_core.depthfile import load_depth, save_depth
from caster_core.environment import environment_report, warn_untested
from caster_core.errors import BadInputError, CasterError, SpecError, StageError
from caster_core.logs import get_logger
from caster_core.pipeline import artifacts
from caster_core.pipeline.progress import NoProgress, Progress
from caster_core.pipeline.rundir import (
    ANSWERS,
    TEMP_PREFIX,
    ItemRecords,
    content_hash,
    file_hash,
    read_json,
    write_json,
    write_text,
)
from caster_core.pipeline.spec import ResolvedPipeline, StagePlan
from caster_core.registry import Registry
from caster_core.specs import SceneSpec, TaskSpec
from caster_core.tasks import resolve_task, twin_task
from caster_core.types import FeatureReference, ObjectTrack, Observation, Verdict, Video

Item = str


@dataclass
class RunResult:
    """What a run produced, as read back from the run directory."""

    run_dir: Path
    task: TaskSpec
    observation: Observation
    videos: Mapping[int, Video] = field(default_factory=dict)  # read from the run directory on first access
    verdicts: dict[int, Verdict] = field(default_factory=dict)
    kept: list[int] = field(default_factory=list)
    tracks: dict[int, dict[str, ObjectTrack]] = field(default_factory=dict)
    reference: FeatureReference | None = None
    runs: dict[int, dict[str, Any]] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)


def seed_item(seed: int) -> Item:
    return f"seed_{seed:03d}"


class LazyItems(Mapping[Item, Any]):
    """A stage's items, each read back from the run directory on first access and kept until
    :meth:`forget`.

    A later stage whose own items are all cached never touches its inputs, so a run that
    resumes from another's videos (the bench's second and third methods) does not decode them.
    """

    def __init__(self, items: Sequence[Item], load: Callable[[Item], Any]) -> None:
        self._items = list(items)
        self._known = set(self._items)
        self._load = load
        self._loaded: dict[Item, Any] = {}

    def __getitem__(self, item: Item) -> Any:
        if item not in self._loaded:
            if item not in self._known:
                raise KeyError(item)
            self._loaded[item] = self._load(item)
        return self._loaded[item]

    def __iter__(self) -> Iterator[Item]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def replace(self, loaded: Mapping[Item, Any]) -> None:
        """Use ``loaded`` for its items (already read back)."""
        assert set(loaded) <= self._known
        self._loaded.update(loaded)

    def add(self, item: Item) -> None:
        """One more item, read back when first asked for."""
        if item not in self._known:
            self._items.append(item)
            self._known.add(item)

    def forget(self, item: Item) -> None:
        """Drop what was read of ``item`` (a video's gigabytes); the next access reads it again."""
        self._loaded.pop(item, None)


@contextlib.contextmanager
def _all(stages: Iterable[_StageRun]) -> Iterator[None]:
    """Enter ``stages`` in order and leave them in the same order (hooks in pipeline order)."""
    entered = []
    try:
        for stage in stages:
            entered.append(stage.__enter__())
        yield
    except BaseException as exc:
        for stage in entered:
            stage.__exit__(type(exc), exc, exc.__traceback__)
        raise
    for stage in entered:
        stage.__exit__(None, None, None)


class _StageRun:
    """One stage's items computed, or read back from their cache records, one at a time
    (:meth:`run`), and reported as one stage: its hooks, manifest entry, counts and time (the
    sum of its items' times). A context manager; :attr:`results` holds the items run so far."""

    def __init__(self, run: _Run, plan: StagePlan, key_inputs: Callable[[Item], Any],
                 compute: Callable[[Any, Item], list[Path]], load: Callable[[Path, Item], Any]) -> None:
        self._run, self._plan = run, plan
        self._key_inputs, self._compute = key_inputs, compute
        self._folder = run.run_dir / plan.key
        self._records = ItemRecords(self._folder)
        self._fingerprint = run._fingerprint(plan)
        self.results = LazyItems([], lambda item: load(self._folder, item))
        self.cached = self.computed = 0
        self.duration_s = 0.0

    @property
    def plugin_name(self) -> str:
        return self._plan.spec.name

    @property
    def _stats(self) -> dict[str, Any]:
        return self._run.stage_stats[self._plan.key]

    def __enter__(self) -> _StageRun:
        self._folder.mkdir(parents=True, exist_ok=True)
        name = self._plan.spec.name
        self._run.hooks.hook.caster_stage_started(run_dir=self._run.run_dir, stage=self._plan.key, plugin=name)
        self._run.stage_stats[self._plan.key] = {"plugin": name, "status": "running", "items": 0}
        self._run._write_manifest("running")
        return self

    def run(self, item: Item, read_back: bool = True) -> None:
        """Compute ``item`` unless its record matches (with ``resume``); then, with
        ``read_back``, read it back within the stage's time."""
        start = time.perf_counter()
        self.results.add(item)
        self._stats["items"] += 1
        key = content_hash(self._fingerprint, item, self._key_inputs(item))
        if self._run.resume and self._records.is_done(item, key):
            self.cached += 1
        else:
            try:
                files = self._compute(self._run._plugin(self._plan), item)
            except KeyboardInterrupt:
                self._stats["status"] = "interrupted"
                raise
            except Exception as exc:  # noqa: BLE001 - reported with stage and plugin
                error = StageError(self._plan.key, self._plan.spec.name, exc)
                self._stats.update(status="failed", error=error.message, failed_item=item)
                raise error from exc
            self._records.mark_done(item, key, files)
            self.computed += 1
        if read_back:
            self.results[item]
        self.duration_s += time.perf_counter() - start

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is not None:
            if self._stats["status"] == "running":  # another stage of its chain failed or was interrupted
                self._stats["status"] = "stopped"
            return
        self._stats.update(status="finished", cached=self.cached, computed=self.computed, duration_s=round(self.duration_s, 3))
        self._run._write_manifest("running")
        self._run.hooks.hook.caster_stage_finished(
            run_dir=self._run.run_dir, stage=self._plan.key, plugin=self._plan.spec.name, duration_s=self.duration_s,
            cached=self.cached, computed=self.computed,
        )


class _Run:
    def __init__(self, resolved: ResolvedPipeline, registry: Registry, run_dir: Path, resume: bool, hooks: Any, progress: Progress) -> None:
        self.resolved = resolved
        self.spec = resolved.spec
        self.registry = registry
        self.run_dir = run_dir
        self.resume = resume
        self.hooks = hooks
        self.progress = progress
        self.plugins: dict[str, Any] = {}
        self.manifest: dict[str, Any] = {}
        self.stage_stats: dict[str, dict[str, Any]] = {}

    # --- bookkeeping -------------------------------------------------------------------------

    def _plugin_info(self, plan: StagePlan) -> dict[str, Any]:
        entry = self.registry.find(plan.spec.name, plan.key)
        return {"plugin": plan.spec.name, "kind": plan.spec.kind.value, "distribution": entry.distribution, "version": entry.version}

    def _fingerprint(self, plan: StagePlan) -> str:
        info = self._plugin_info(plan)
        config = plan.config.model_dump(mode="json")
        return content_hash(plan.key, info, config, plan.spec.contract_version, config_file_hashes(plan.config))

    def _write_manifest(self, status: str) -> None:
        self.manifest.update(status=status, stages=self.stage_stats)
        write_json(self.run_dir / "manifest.json", self.manifest)

    def finish_with(self, status: str, error: BaseException | None) -> None:
        """Record in the manifest how a run that did not finish ended."""
        if error is not None:
            self.manifest["error"] = error.message if isinstance(error, CasterError) else f"{type(error).__name__}: {error}"
        self._write_manifest(status)

    def _plugin(self, plan: StagePlan) -> Any:
        if plan.key not in self.plugins:
            self.plugins[plan.key] = plan.spec.create(plan.config)
        return self.plugins[plan.key]

    # --- the generic per-item stage ----------------------------------------------------------

    def _stage(
        self,
        plan: StagePlan,
        items: Sequence[Item],
        key_inputs: Callable[[Item], Any],
        compute: Callable[[Any, Item], list[Path]],
        load: Callable[[Path, Item], Any],
        lazy: bool = False,
    ) -> LazyItems:
        """Run ``compute(plugin, item)`` for every item not already done, then load every item.

        ``key_inputs(item)`` gives the content hashes the item depends on; ``compute`` writes
        the item's files into the stage folder and returns them. ``lazy`` loads an item only
        when it is first looked up (:class:`LazyItems`).
        """
        with _StageRun(self, plan, key_inputs, compute, load) as stage, \
                self.progress.track(f"{plan.key} ({plan.spec.name})", total=len(items)) as advance:
            for item in items:
                stage.run(item, read_back=not lazy)
                advance()
        return stage.results

    def _item_hashes(self, stage: str, item: Item) -> dict[str, str]:
        return read_json(self.run_dir / stage / f"{item}.record.json")["files"]

    # --- stages ------------------------------------------------------------------------------

    def _observation(self, task: TaskSpec) -> tuple[Observation, str]:
        if self.spec.observation is not None:
            observation = artifacts.load_observation(self.spec.observation)
            source = file_hash(self.spec.observation)
        else:
            plan = self.resolved.stage("simulator")
            if plan is None or "render" not in plan.spec.capabilities or not task.scene.cameras:
                raise SpecError(
                    "observation: no observation file is given and no twin can render one",
                    "set observation: PATH.npz, or a stages.simulator that renders and a camera in the task's scene",
                )
            simulator = self._plugin(plan)
            simulator.load(task.scene)
            observation = simulator.render(task.scene.cameras[0].name)
            source = content_hash(self._fingerprint(plan), task.model_dump(mode="json"))
        artifacts.save_observation(self.run_dir, observation)
        return artifacts.load_observation(self.run_dir / "observation.npz"), source

    def _segment(self, plan: StagePlan, task: TaskSpec, observation: Observation,
                 observation_hash: str) -> tuple[Observation, str, dict[str, NDArray[np.bool_]]]:
        names = task.scene.object_names()
        objects = task.object_descriptions()

        def compute(segmenter: Any, item: Item) -> list[Path]:
            masks = segmenter.segment(observation, objects)
            missing = sorted(set(names) - set(masks))
            if missing:
                raise BadInputError(f"the segmenter returned no masks for {missing}")
            return artifacts.save_masks(self.run_dir / plan.key, item, masks)

        masks = self._stage(plan, ["masks"], lambda item: (observation_hash, objects), compute, artifacts.load_masks)["masks"]
        segmentation = np.zeros(observation.depth.shape, dtype=np.int32)
        labels = {}
        for index, name in enumerate(names, start=1):
            segmentation[masks[name]] = index
            labels[index] = name
        segmented = Observation(
            rgb=observation.rgb, depth=observation.depth, intrinsics=observation.intrinsics,
            X_WC=observation.X_WC, segmentation=segmentation, labels=labels,
        )
        return segmented, content_hash(observation_hash, self._item_hashes(plan.key, "masks")), masks

    def _build_twin(self, plan: StagePlan, task: TaskSpec, observation: Observation, masks: dict[str, NDArray[np.bool_]],
                    observation_hash: str) -> tuple[TaskSpec, str]:
        """The task with its scene replaced by the one the twin builder builds from the picture
        (``twin_builder/scene.yaml``); the task's robot stays (the picture's ``W`` is its base
        frame). Every later stage sees this task; the evaluation worlds stay the task file's."""

        def compute(builder: Any, item: Item) -> list[Path]:
            scene = builder.build(observation, masks)
            if not isinstance(scene, SceneSpec):
                raise CasterError(f"build returned a {type(scene).__name__}, not a SceneSpec")
            path = self.run_dir / plan.key / f"{item}.yaml"
            write_text(path, yaml.safe_dump(scene.model_dump(mode="json"), sort_keys=False))
            return [path]

        def load(folder: Path, item: Item) -> SceneSpec:
            return SceneSpec.model_validate(yaml.safe_load((folder / f"{item}.yaml").read_text()))

        built = self._stage(plan, ["scene"], lambda item: observation_hash, compute, load)["scene"]
        return twin_task(task, built), content_hash(observation_hash, self._item_hashes(plan.key, "scene"))

    def execute(self) -> RunResult:
        spec = self.spec
        started = time.perf_counter()
        environment = environment_report()
        warn_untested(get_logger(run=self.run_dir.name), environment["versions"])
        self.manifest = {
            "pipeline": spec.name,
            "seed": spec.seed,
            "caster_core_version": caster_core.__version__,
            "python": platform.python_version(),
            "platform": platform.platform(),
            "plugins": {plan.key: self._plugin_info(plan) for plan in self.resolved.stages},
            "environment": environment,
        }
        write_text(self.run_dir / "spec.yaml", yaml.safe_dump(self.resolved.to_data(), sort_keys=False))
        self._write_manifest("running")

        task = resolve_task(spec.task, self.registry)
        task_data = task.model_dump(mode="json")
        write_text(self.run_dir / "task.yaml", yaml.safe_dump(task_data, sort_keys=False))
        self.manifest["task"] = task.name
        task_hash = content_hash(task_data)
        clock_spec = spec.clock or task.clock
        clock = clock_spec.model_dump()

        observation, observation_hash = self._observation(task)
        judged, judged_hash = task, task_hash  # the task file's: its scene makes the evaluation worlds
        if (plan := self.resolved.stage("segmenter")) is not None:
            observation, observation_hash, masks = self._segment(plan, task, observation, observation_hash)
            if (plan := self.resolved.stage("twin_builder")) is not None:
                task, twin_hash = self._build_twin(plan, task, observation, masks, observation_hash)
                task_hash = content_hash(task_hash, twin_hash)
        result = RunResult(run_dir=self.run_dir, task=task, observation=observation)

        seeds = list(range(spec.first_video_seed, spec.first_video_seed + spec.num_videos))
        items = [seed_item(s) for s in seeds]
        seed_of = dict(zip(items, seeds, strict=True))
        video_plan = self.resolved.stage("video_generator")
        if video_plan is not None:
            folder = self.run_dir / video_plan.key

            def generate(generator: Any, item: Item) -> list[Path]:
                truth = None
                # the video model imagines from the picture; a scripted one knows the task file's scene
                args = (judged, observation, seed_of[item], clock_spec.num_frames, clock_spec.fps)
                if "ground_truth" in video_plan.spec.capabilities:  # saved beside the video, never passed on
                    video, truth = generator.generate_with_truth(*args)
                else:
                    video = generator.generate(*args)
                if not isinstance(video, Video) or video.num_frames != clock_spec.num_frames:
                    got = video.num_frames if isinstance(video, Video) else type(video).__name__
                    raise CasterError(f"expected a Video of {clock_spec.num_frames} frames, got {got}")
                files = artifacts.save_video(folder, item, video)
                if truth is not None:
                    from caster_core.truthfile import save_truth

                    files += save_truth(folder, item, truth)
                return files

            videos = self._stage(
                video_plan, items, lambda item: (judged_hash, observation_hash, clock), generate, artifacts.load_video, lazy=True
            )
            result.videos = LazyItems([seed_of[i] for i in items], lambda seed: videos[seed_item(seed)])
            kept = list(items)
            inputs: dict[Item, Any] = {i: self._item_hashes(video_plan.key, i) for i in items}

            validator_plan, depth_plan, tracker_plan = (self.resolved.stage(k) for k in ("validator", "depth_estimator", "tracker"))

            def validate(validator: Any, item: Item) -> list[Path]:
                return artifacts.save_verdict(self.run_dir / "validator", item, validator.validate(videos[item], task, observation))

            def estimate(estimator: Any, item: Item) -> list[Path]:
                video = videos[item]
                depth = np.asarray(estimator.estimate(video), dtype=np.float32)
                if depth.shape != video.frames.shape[:3]:
                    raise CasterError(f"depth must be {video.frames.shape[:3]}, got {depth.shape}")
                path = self.run_dir / "depth_estimator" / f"{item}.depth.npz"
                # uint16 mm only when the estimator says its depth is metric, else float16
                save_depth(path, depth, "metric" if getattr(estimator, "depth_kind", None) == "metric" else "relative")
                return [path]

            def with_depth(folder: Path, item: Item) -> Video:
                video = videos[item]
                depth = load_depth(folder / f"{item}.depth.npz")
                return Video(frames=video.frames, fps=video.fps, depth=depth, provenance=video.provenance)

            def track(tracker: Any, item: Item) -> list[Path]:
                assert tracker_plan is not None
                return artifacts.save_tracks(self.run_dir / "tracker", item, trackmemo.track(
                    tracker, tracker_plan.spec.name, tracker_plan.config, videos[item], observation, task))

            # One video at a time through the validator, the depth estimator and the tracker, then
            # dropped: a run holds one decoded video (up to 0.7 GB), not all of them, and the
            # tracker asks for the same Video object the validator just tracked (trackmemo).
            runs: dict[str, _StageRun] = {}
            if validator_plan is not None:
                runs["validator"] = _StageRun(self, validator_plan, lambda item: (inputs[item], task_hash), validate,
                                              artifacts.load_verdict)
            if depth_plan is not None:
                runs["depth_estimator"] = _StageRun(self, depth_plan, lambda item: inputs[item], estimate, with_depth)
            if tracker_plan is not None:
                runs["tracker"] = _StageRun(self, tracker_plan, lambda item: (inputs[item], observation_hash, task_hash),
                                            track, artifacts.load_tracks)
            label = " -> ".join(f"{key} ({stage.plugin_name})" for key, stage in runs.items())
            with _all(runs.values()), self.progress.track(label, total=len(items)) if runs else contextlib.nullcontext(None) as advance:
                for item in items if runs else ():
                    if "validator" in runs:
                        runs["validator"].run(item)
                        if not runs["validator"].results[item].passed:
                            kept.remove(item)
                    if item in kept and "depth_estimator" in runs and videos[item].depth is None:
                        runs["depth_estimator"].run(item)
                        videos.replace({item: runs["depth_estimator"].results[item]})
                        runs["depth_estimator"].results.forget(item)
                        inputs[item] = (inputs[item], self._item_hashes("depth_estimator", item))
                    if item in kept and "tracker" in runs:
                        runs["tracker"].run(item)
                    videos.forget(item)
                    advance()
            if "validator" in runs:
                result.verdicts = {seed_of[i]: v for i, v in runs["validator"].results.items()}
            result.kept = [seed_of[i] for i in kept]

            if "tracker" in runs:
                tracks = runs["tracker"].results
                result.tracks = {seed_of[i]: t for i, t in tracks.items()}

                if (plan := self.resolved.stage("feature_extractor")) is not None:
                    if not kept:
                        raise StageError(plan.key, plan.spec.name, CasterError(
                            "no video passed validation, so there is nothing to extract features from",
                            "generate more videos (num_videos) or relax the validator's threshold",
                        ))
                    track_hashes = [self._item_hashes("tracker", i) for i in kept]
                    result.reference = self._stage(
                        plan, ["reference"], lambda item: (track_hashes, task_hash),
                        lambda extractor, item: artifacts.save_reference(
                            self.run_dir / plan.key, item, extractor.fit([tracks[i] for i in kept], task)
                        ),
                        artifacts.load_reference,
                    )["reference"]

                    if (plan := self.resolved.stage("optimizer")) is not None:
                        kept_seeds = tuple(seed_of[i] for i in kept)
                        run_tracks = {seed_of[i]: tracks[i] for i in kept}
                        reference_hash = self._item_hashes("feature_extractor", "reference")
                        def on_clock(t: TaskSpec) -> TaskSpec:
                            return t.model_copy(update={"clock": clock_spec, "horizon_s": min(t.horizon_s, clock_spec.duration_s)})

                        result.runs = self._transfer(plan, on_clock(task), on_clock(judged), kept_seeds, run_tracks, result.reference,
                                                     {seed_of[i]: self._item_hashes("tracker", i) for i in kept},
                                                     (reference_hash, task_hash))

        result.summary = self._summary(result, time.perf_counter() - started)
        write_json(self.run_dir / "summary.json", result.summary)
        self._write_manifest("finished")
        self.hooks.hook.caster_run_finished(run_dir=self.run_dir, summary=result.summary)
        return result

    def _transfer(self, plan: StagePlan, task: TaskSpec, judged: TaskSpec, videos: tuple[int, ...],
                  tracks: dict[int, dict[str, ObjectTrack]], reference: FeatureReference, track_hashes: dict[int, Any],
                  shared_hash: Any) -> dict[int, dict[str, Any]]:
        """The optimizer stage (:mod:`.transfer`): one item per run, optimized in ``task``'s
        scene and judged in evaluation worlds of ``judged``'s."""
        from caster_core.pipeline import transfer as tr

        sim_plan = self.resolved.stage("simulator")
        extractor_plan = self.resolved.stage("feature_extractor")
        assert sim_plan is not None and extractor_plan is not None  # required by the stage table
        twin = self._plugin(sim_plan)
        twin.load(task.scene)
        extractor = self._plugin(extractor_plan)
        single = "single_video" in extractor_plan.spec.capabilities
        ctx = tr.TransferContext(
            task=task, judged=judged, transfer=self.spec.transfer, seed=self.spec.seed, videos=videos, tracks=tracks,
            reference=reference, twin=twin, feature_extractor=extractor,
            new_simulator=lambda: sim_plan.spec.create(sim_plan.config),
            fit_one=(lambda video_tracks: extractor.fit([video_tracks], task)) if single else None,
            searches="search" in plan.spec.capabilities,
        )
        settings = (self.spec.transfer.model_dump(mode="json"), self.spec.seed, self._fingerprint(sim_plan),
                    self._fingerprint(extractor_plan), shared_hash)
        items = [tr.run_item(r) for r in range(self.spec.transfer.runs)]
        video_of = {tr.run_item(r): (videos[r] if r < len(videos) else None) for r in range(len(items))}
        runs = self._stage(
            plan, items, lambda item: (settings, track_hashes.get(video_of[item])),
            lambda optimizer, item: tr.run_transfer(ctx, optimizer, items.index(item), self.run_dir / plan.key),
            lambda folder, item: read_json(folder / f"{item}.json"),
        )
        records = {int(item.split("_")[1]): record for item, record in runs.items()}
        self._transfer_pictures(judged, records, ctx, plan.key)
        return records

    def _transfer_pictures(self, task: TaskSpec, records: dict[int, dict[str, Any]], ctx: Any, stage: str) -> None:
        """``plots/reference.png``, ``plots/cost.png`` and, when the twin renders, the best
        execution re-run in its evaluation world as ``<stage>/best_rollout.mp4``."""
        from caster_core import plots
        from caster_core.evaluation import perturb_scene
        from caster_core.pipeline import transfer as tr
        from caster_core.trajectoryfile import read_trajectory
        from caster_core.types import OptHistory

        folder = self.run_dir / "plots"
        plots.save_png(folder / "reference.png", plots.reference_plot(ctx.reference, task.clock.times_s()))
        histories, labels = [], []
        for r, record in sorted(records.items()):
            path = self.run_dir / stage / f"run_{r:03d}.npz"
            if path.is_file():
                with np.load(path) as data:
                    histories.append(OptHistory(*(data[f"history_{n}"] for n in
                                                  ("best_cost", "best_violation", "mean_cost", "feasible_fraction", "evaluations"))))
                labels.append(f"run {r} (video {record['video_seed']})")
        if histories:
            plots.save_png(folder / "cost.png", plots.cost_plot(histories, labels))
        executed = [(r, x) for r, record in records.items() if record["status"] == "executed" for x in record["executions"]]
        sim_plan = self.resolved.stage("simulator")
        if not (executed and self.spec.transfer.render and sim_plan is not None and "render" in sim_plan.spec.capabilities
                and task.scene.cameras):
            return
        r, best = min(executed, key=lambda rx: tr.execution_rank(rx[1]))
        stem = self.run_dir / stage / f"run_{r:03d}_exec_{best['execution']}"
        provenance = {"run": r, "execution": best["execution"], "success": best["success"], "cost": best["cost"],
                      "world": "evaluation world of that execution", "trajectory_sha256": file_hash(stem.with_suffix(".npz"))}
        done = self.run_dir / stage / "best_rollout.json"
        if done.is_file() and (self.run_dir / stage / "best_rollout.mp4").is_file() and \
                read_json(done).get("provenance") == provenance:
            return  # a resumed run: this very trajectory is rendered already
        trajectory = read_trajectory(stem)
        world = perturb_scene(task.scene, tr.evaluation_world_seed(self.spec.seed, r, best["execution"]),
                              self.spec.transfer.evaluation_world)
        simulator = ctx.new_simulator()
        render = getattr(simulator, "render_rollout", None)
        if callable(render):
            simulator.load(world)
            frames = render(trajectory.joint_positions, trajectory.gripper_commands, task.clock.fps, task.scene.cameras[0].name)
            artifacts.save_video(self.run_dir / stage, "best_rollout", Video(frames=frames, fps=task.clock.fps, provenance=provenance))

    def _summary(self, result: RunResult, duration_s: float) -> dict[str, Any]:
        return {
            "pipeline": self.spec.name,
            "task": result.task.name,
            "videos": len(result.videos),
            "verdicts": {seed_item(s): {"score": v.score, "passed": v.passed} for s, v in result.verdicts.items()},
            "kept": result.kept,
            "tracked": sorted(result.tracks),
            "reference_shape": list(result.reference.reference.shape) if result.reference is not None else None,
            **({"transfer": transfer_summary(result.task, result.runs)} if result.runs else {}),
            "stages": {k: {"cached": v.get("cached"), "computed": v.get("computed"), "duration_s": v.get("duration_s")} for k, v in self.stage_stats.items()},
            "duration_s": round(duration_s, 3),
        }


def transfer_summary(task: TaskSpec, runs: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Success of the optimizer stage's runs: mean and standard error over runs (each run's
    score the share of its executions that succeeded; a run without trajectory scores 0), and
    ``failures``: the executions per stage they failed at (:mod:`caster_core.failures`), with
    ``no_trajectory`` the runs that had none."""
    from caster_core.evaluation import RunOutcome, summarize
    from caster_core.failures import count_categories

    outcomes = [
        [RunOutcome(success=bool(x["success"]), reason=x["reason"]) for x in record["executions"]]
        if record["status"] == "executed" else RunOutcome(success=None, reason=record["reason"])
        for _, record in sorted(runs.items())
    ]
    summary = summarize(outcomes, task.name).to_dict()
    summary["failed_runs"] = {f"run_{r:03d}": rec["reason"] for r, rec in sorted(runs.items()) if rec["status"] != "executed"}
    summary["failures"] = count_categories(
        [x["failure"] for rec in runs.values() if rec["status"] == "executed" for x in rec["executions"]],
        runs_without_trajectory=sum(rec["status"] != "executed" for rec in runs.values()),
    )
    return summary


def _files_named(path: Path) -> list[Path]:
    """The files a config path names: the file, the files under the folder, or, for a name
    with ``{...}`` fields (``videos/seed_{seed:03d}.mp4``), the files of its folder that match."""
    if path.is_file():
        return [path]
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file())
    if "{" in path.name and path.parent.is_dir():
        return sorted(p for p in path.parent.glob(re.sub(r"\{[^{}]*\}", "*", path.name)) if p.is_file())
    return []


def config_file_hashes(config: Any) -> dict[str, str]:
    """Content hashes of the files a plugin's config names (``Path`` fields), so that an edited
    input file invalidates the stage's cache."""
    hashes: dict[str, str] = {}
    for name in type(config).model_fields:
        value = getattr(config, name)
        for path in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(path, Path):
                hashes.update({str(f): file_hash(f) for f in _files_named(path)})
    return hashes


def prepare_run_dir(out: Path, resume: bool) -> Path:
    """Create ``out``; refuse to write into a non-empty folder unless resuming."""
    if out.exists() and not out.is_dir():
        raise BadInputError(f"--out {out} is a file", "choose a folder for the run")
    if out.is_dir() and any(out.iterdir()) and not resume:
        raise BadInputError(f"run directory {out} already holds a run", "pass --resume to continue it, or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    for leftover in out.glob(f"**/{TEMP_PREFIX}*"):
        if leftover.is_file():  # a write that a crash interrupted
            leftover.unlink()
    return out


def run_pipeline(
    resolved: ResolvedPipeline,
    registry: Registry,
    out: Path,
    *,
    resume: bool = False,
    hooks: Any | None = None,
    progress: Progress | None = None,
) -> RunResult:
    """Run ``resolved`` into the run directory ``out`` (see the module docstring)."""
    from caster_core.hooks import plugin_manager

    run_dir = prepare_run_dir(out, resume)
    run = _Run(resolved, registry, run_dir, resume, hooks or plugin_manager(), progress or NoProgress())
    try:
        with answers_in(run_dir / ANSWERS):  # model answers are kept with the run and reused
            return run.execute()
    except KeyboardInterrupt:
        run.finish_with("interrupted", None)
        raise
    except Exception as exc:
        run.finish_with("failed", exc)
        raise


def default_run_dir(resolved: ResolvedPipeline, root: Path = Path("runs")) -> Path:
    """``runs/<pipeline name>``."""
    return root / resolved.spec.name

