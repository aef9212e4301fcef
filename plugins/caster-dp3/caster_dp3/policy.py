"""The ``dp3_policy`` Policy (DP3-LONG): one DP3-style diffusion policy over whole demonstrations;
and ``dp3_short`` (DP3-SHORT, :class:`DP3ShortPolicy`): one such policy per learned skill.

Each step the observation's cloud (cropped to ``workspace_W``) is reduced to ``num_points`` by
farthest point sampling, encoded, and one chain of ``H x 10`` rows is denoised by DDIM from
Gaussian noise seeded by the episode's seed and the step's index: the commanded TCP poses of
the next ``H`` frames in ``W`` (their 6D rotations re-orthonormalised) and gripper commands
clipped to [0, 1]. The progress head's estimate of how much of the demonstration's motion lies
behind the observation says ``done`` once it reaches ``done_progress``. No proprioception
unless ``proprioception`` is set: the cloud shows where the arm is.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration
from caster_core.errors import BadInputError, ConfigError, MissingFileError
from caster_core.geometry import pose_to_matrix
from caster_core.model_runtime import require_modules, resolve_device
from caster_core.policy import PolicyObservation, PolicyStep
from caster_core.skills import ACTION_SIZE, actions_from_poses, pose_from_9d
from caster_dp3.policy_config import DP3PolicyConfig, policy_fields_dump, policy_fingerprint
from caster_dp3.specs import INSTALL

__all__ = ["DP3Policy", "DP3ShortPolicy", "EPISODE", "POLICY_FORMAT"]

POLICY_FORMAT = "caster-dp3-policy/1"
EPISODE = "episode"
"""The key of the one policy ``dp3_policy`` learns."""

F = NDArray[np.float64]


def _noise_seed(seed: int, index: int, key: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}:{index}:{key}".encode()).digest()[:8], "little") >> 1


class DP3Policy:
    """DP3-LONG (module docstring). ``fit``, ``save``, ``load``, ``reset``, ``act``."""

    name = "dp3_policy"
    kind = "dp3_policy"

    def __init__(self, config: DP3PolicyConfig) -> None:
        require_modules(self.name, ("torch",), INSTALL)
        from caster_dp3.policy_training import cloud_settings
        from caster_dp3.schedule import NoiseSchedule

        self.config = config
        self.device = resolve_device(self.name, config.device)
        self.cloud_settings = cloud_settings(config)
        self._schedule = NoiseSchedule(config.train_timesteps, config.beta_min, config.beta_max, config.prediction)
        self._fingerprint = policy_fingerprint(config)
        self._trained: dict[str, Any] = {}  # key -> TrainedPolicy
        self._nets: dict[str, Any] = {}  # key -> PolicyNet
        self._seed, self._index = 0, 0

    # --- learning -------------------------------------------------------------------------

    def fit(self, demos: Sequence[Demonstration], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        """One policy over every recorded frame of every demonstration (checkpoints in
        ``folder``, resumed when they match this config, these demonstrations and this seed)."""
        from caster_core.skill_data import commanded_tcp

        if not demos:
            raise BadInputError(f"{self.name}: fit got no demonstrations", "pass the demonstrations to learn from")
        examples = []
        for demo in demos:
            examples += self._examples(demo, seed, commanded_tcp(demo), None)[0]
        self._train({EPISODE: examples}, seed, Path(folder), progress)

    def _examples(self, demo: Demonstration, seed: int, X_WT: F, spans: Sequence[tuple[int, int]] | None) -> list[list[Any]]:
        from caster_dp3.policy_training import policy_examples

        return policy_examples(demo, self.config, seed, X_WT, spans)

    def _train(self, groups: Mapping[str, Sequence[Any]], seed: int, folder: Path,
               progress: Callable[[Mapping[str, Any]], None] | None) -> None:
        from caster_dp3.policy_training import PolicyData, train_policy
        from caster_dp3.training import torch_runtime

        pool = max(self.config.num_points, int(round(self.config.pool_factor * self.config.num_points)))
        trained, nets = {}, {}
        with torch_runtime(self.config, self.device):  # type: ignore[arg-type] - reads num_threads only
            for key in sorted(groups):
                if not groups[key]:
                    raise BadInputError(f"{self.name}: no observation with points for '{key}'",
                                        "check the demonstrations' cameras and the workspace box (workspace_W)")
                data = PolicyData.of(key, groups[key], pool)
                trained[key] = train_policy(data, self.config, seed, folder, self.device, progress)
                nets[key] = trained[key].build(self.config, self.device)
        self._trained, self._nets = trained, nets

    def policies(self) -> tuple[str, ...]:
        """The keys of the learned policies, sorted (``episode`` for DP3-LONG)."""
        return tuple(sorted(self._trained))

    # --- acting -------------------------------------------------------------------------------

    def reset(self, task_prompt: str, seed: int, skills: Sequence[str] = ()) -> None:
        """A new episode: its draws come from ``seed``; the prompt and skills are not used."""
        self._seed, self._index = int(seed), 0

    def act(self, observation: PolicyObservation) -> PolicyStep:
        X_WT, grip, progress = self._draw(EPISODE, observation)
        return PolicyStep(X_WT, grip, done=progress >= self.config.done_progress)

    def _draw(self, key: str, observation: PolicyObservation) -> tuple[F, F, float]:
        """The targets ``(H, 4, 4)``, gripper commands ``(H,)`` and progress of policy ``key``
        for ``observation`` (the episode's next draw)."""
        import torch

        from caster_dp3.fps import resample_indices
        from caster_dp3.training import torch_runtime

        if key not in self._trained:
            raise BadInputError(f"{self.name}: no learned policy '{key}'",
                                f"learned: {', '.join(self.policies()) or 'none (fit or load first)'}")
        points = np.asarray(observation.points_W, np.float64)
        points = points[self.cloud_settings.inside(points)]
        if len(points) == 0:
            raise BadInputError(f"{self.name}: the observation has no points in the workspace {self.config.workspace_W}",
                                "check the cameras and workspace_W")
        trained, net = self._trained[key], self._nets[key]
        pick = resample_indices(points, self.config.num_points)
        if self.config.proprioception:
            if observation.tcp_W is None or observation.grip is None:
                raise BadInputError(f"{self.name}: proprioception is on but the observation has no tcp_W and grip",
                                    "give the robot's TCP and gripper command, or set proprioception false")
            from caster_core.geometry import matrix_to_pose

            start = actions_from_poses(matrix_to_pose(observation.tcp_W), observation.grip)
        else:
            start = np.zeros(ACTION_SIZE)
        generator = torch.Generator().manual_seed(_noise_seed(self._seed, self._index, key))
        self._index += 1
        noise = torch.randn((1, self.config.horizon, ACTION_SIZE), generator=generator)
        with torch_runtime(self.config, self.device), torch.inference_mode():  # type: ignore[arg-type]
            cloud = torch.as_tensor(trained.point_stats.normalize(points[pick][None]).astype(np.float32), device=self.device)
            start_t = torch.as_tensor(trained.start_stats.normalize(start[None]).astype(np.float32), device=self.device)
            cond, progress = net.encode(cloud, start_t)
            x0 = self._schedule.ddim_sample(lambda x, t: net(x, t, cond), noise.to(self.device), self.config.ddim_steps,
                                            self.config.clip_sample)
        rows = trained.row_stats.denormalize(x0.double().cpu().numpy())[0]
        X_WT = np.stack([pose_to_matrix(p) for p in pose_from_9d(rows[:, :9])])
        return X_WT, np.clip(rows[:, 9], 0.0, 1.0), float(progress[0])

    # --- the file -------------------------------------------------------------------------------

    def save(self, path: Path) -> None:
        """Every learned policy in one file (weights, normalisation, fingerprints, the config)."""
        import torch

        if not self._trained:
            raise BadInputError(f"{self.name}: nothing to save", "fit the policy first")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {"format": POLICY_FORMAT, "kind": self.kind, "config": policy_fields_dump(self.config),
                 "config_fingerprint": self._fingerprint, "policies": {k: t.to_state() for k, t in sorted(self._trained.items())},
                 **self._extra_state()}
        partial = path.with_name(path.name + ".partial")
        torch.save(state, partial)
        os.replace(partial, path)

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra(self, state: Mapping[str, Any]) -> None:
        return None

    def load(self, path: Path) -> None:
        """Replace the learned policies with those of a file :meth:`save` wrote with the same
        config (fields that only change how it runs may differ)."""
        import torch

        from caster_dp3.policy_training import TrainedPolicy

        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"{self.name}: no saved policy at {path}", "train one with `caster policy train`")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - not a torch file, truncated, ...
            raise BadInputError(f"{self.name}: {path} is not a saved policy ({type(exc).__name__}: {exc})",
                                "point load at a file written by save") from None
        if not isinstance(state, dict) or state.get("format") != POLICY_FORMAT:
            raise BadInputError(f"{self.name}: {path} is not a {POLICY_FORMAT} file", "point load at a file written by save")
        if state.get("kind") != self.kind:
            raise BadInputError(f"{self.name}: {path} holds a {state.get('kind')} policy", f"load it with the {state.get('kind')} plugin")
        mine, theirs = policy_fields_dump(self.config), dict(state.get("config", {}))
        differ = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        if differ:
            detail = "; ".join(f"{k}: file {theirs.get(k)!r}, this {mine.get(k)!r}" for k in differ[:6])
            raise ConfigError(f"{self.name}: {path} was saved with a different config ({detail})",
                              "build the policy with the config it was saved with")
        trained = {key: TrainedPolicy.from_state(value) for key, value in state["policies"].items()}
        self._trained = trained
        self._nets = {key: t.build(self.config, self.device) for key, t in trained.items()}
        self._load_extra(state)


class DP3ShortPolicy(DP3Policy):
    """DP3-SHORT: one policy (as ``dp3_policy``'s) per learned skill, trained on the frames of
    that skill's segments (a TemporalSegmenter, ``temporal_segmenter``, cuts the
    demonstrations; its targets past the segment's end hold the segment's last frame, its
    progress head learns the share of the segment's motion). An episode runs the skills given
    to ``reset`` in order (none given: the first demonstration's order); when the running
    skill's progress head reaches ``done_progress`` the next skill acts on the same
    observation, and after the last one the step is ``done``."""

    name = "dp3_short"
    kind = "dp3_short"

    def __init__(self, config: Any) -> None:
        super().__init__(config)
        self._order: tuple[str, ...] = ()
        self._sequence: tuple[str, ...] = ()
        self._current = 0

    def fit(self, demos: Sequence[Demonstration], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        """Cut every demonstration into skills and learn one policy per skill key that has at
        least ``min_examples`` segments."""
        from caster_core.plugin import Kind
        from caster_core.registry import Registry
        from caster_core.skill_data import commanded_tcp

        if not demos:
            raise BadInputError(f"{self.name}: fit got no demonstrations", "pass the demonstrations to learn from")
        cutter = Registry.discover().create(Kind.TEMPORAL_SEGMENTER, self.config.temporal_segmenter)
        groups: dict[str, list[Any]] = {}
        counts: dict[str, int] = {}
        order: tuple[str, ...] = ()
        for demo in demos:
            segments = cutter.segment(demo, demo.task.object_descriptions())
            if segments and not order:
                order = tuple(s.key for s in segments)
            spans = [(s.start, s.end) for s in segments]
            for segment, examples in zip(segments, self._examples(demo, seed, commanded_tcp(demo), spans) if spans else []):
                groups.setdefault(segment.key, []).extend(examples)
                counts[segment.key] = counts.get(segment.key, 0) + 1
        kept = {key: examples for key, examples in groups.items() if counts[key] >= self.config.min_examples}
        if not kept:
            raise BadInputError(f"{self.name}: the temporal segmenter found no skill with {self.config.min_examples} or more segments",
                                "check the demonstrations' gripper signals, or lower min_examples")
        self._train(kept, seed, Path(folder), progress)
        self._order = tuple(key for key in order if key in kept) or self.policies()[:1]

    def skills(self) -> tuple[str, ...]:
        """The learned skill keys, sorted."""
        return self.policies()

    def reset(self, task_prompt: str, seed: int, skills: Sequence[str] = ()) -> None:
        """A new episode running ``skills`` (learned keys) in order; none: the first
        demonstration's order. An unknown key is a BadInputError."""
        super().reset(task_prompt, seed, skills)
        unknown = [key for key in skills if key not in self._trained]
        if unknown:
            raise BadInputError(f"{self.name}: no learned skill {', '.join(unknown)}",
                                f"learned: {', '.join(self.policies()) or 'none (fit or load first)'}")
        self._sequence = tuple(skills) or self._order
        self._current = 0

    def act(self, observation: PolicyObservation) -> PolicyStep:
        if not self._sequence:
            raise BadInputError(f"{self.name}: act before fit or load (no skills to run)", "fit the policy, or load a saved one")
        while True:
            X_WT, grip, progress = self._draw(self._sequence[self._current], observation)
            if progress < self.config.done_progress:
                return PolicyStep(X_WT, grip, done=False)
            if self._current + 1 == len(self._sequence):
                return PolicyStep(X_WT, grip, done=True)
            self._current += 1

    def running(self) -> str | None:
        """The skill key acting now (None before an episode)."""
        return self._sequence[self._current] if self._sequence else None

    def _extra_state(self) -> dict[str, Any]:
        return {"order": list(self._order)}

    def _load_extra(self, state: Mapping[str, Any]) -> None:
        self._order = tuple(state.get("order", [])) or self.policies()[:1]
        self._sequence, self._current = (), 0
