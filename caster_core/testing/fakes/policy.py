"""A fake Policy: the nearest training cloud's demonstrated next frames."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from caster_core.demos import Demonstration
from caster_core.errors import BadInputError, MissingFileError
from caster_core.plugin import Kind, PluginSpec
from caster_core.policy import CloudSettings, PolicyObservation, PolicyStep, demo_observations, motion_progress
from caster_core.specs import PluginConfig

__all__ = ["FAKE_POLICY", "FakePolicy", "FakePolicyConfig"]

F = NDArray[np.float64]

MAX_QUERY_POINTS = 256
"""Training clouds and an observation's cloud are thinned to about this many points (every k-th)."""


class FakePolicyConfig(PluginConfig):
    horizon: int = Field(default=8, ge=1, description="K: frames of targets per step.")
    done_progress: float = Field(default=0.98, gt=0, le=1, description="done once the nearest frame is this far through its demonstration.")


def _chamfer(points: NDArray[np.float32], clouds: list[NDArray[np.float32]]) -> F:
    """``(n,)`` the symmetric mean nearest-point distance from ``points`` to each cloud (inf for
    an empty one)."""
    sizes = np.array([len(c) for c in clouds])
    keep = np.flatnonzero(sizes > 0)
    out = np.full(len(clouds), np.inf)
    if keep.size == 0:
        return out
    every = np.concatenate([clouds[k] for k in keep]).astype(np.float64)
    starts = np.concatenate([[0], np.cumsum(sizes[keep])[:-1]])
    p = points.astype(np.float64)
    d = np.sqrt(np.maximum((p * p).sum(axis=1)[:, None] - 2.0 * p @ every.T + (every * every).sum(axis=1)[None], 0.0))  # (N, total)
    to_cloud = np.minimum.reduceat(d, starts, axis=1).mean(axis=0)
    from_cloud = np.add.reduceat(d.min(axis=0), starts) / sizes[keep]
    out[keep] = to_cloud + from_cloud
    return out


class FakePolicy:
    """Remembers every training observation's cloud (thinned to about :data:`MAX_QUERY_POINTS`)
    with the commanded TCP and gripper of the ``horizon`` frames after it (the last frame
    repeated past the end) and how far through its demonstration it lies
    (:func:`~caster_core.policy.motion_progress`); ``act`` answers with those of the training
    cloud nearest the observation's, thinned alike (symmetric mean nearest-point distance;
    ties: the first), ``done`` once that frame's progress reaches ``done_progress``. No
    randomness."""

    def __init__(self, config: FakePolicyConfig) -> None:
        self.config = config
        self.cloud_settings = CloudSettings()
        self._clouds: list[NDArray[np.float32]] = []
        self._targets: F | None = None  # (n, K, 4, 4)
        self._grips: F | None = None  # (n, K)
        self._progress: F | None = None  # (n,)

    def fit(self, demos: Sequence[Demonstration], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        from caster_core.skill_data import commanded_tcp

        if not demos:
            raise BadInputError("fake_policy: fit got no demonstrations", "pass at least one Demonstration")
        clouds, targets, grips, done = [], [], [], []
        K = self.config.horizon
        for demo in demos:
            X_WT = commanded_tcp(demo)
            labels = motion_progress(X_WT, demo.gripper_targets)
            for item in demo_observations(demo, self.cloud_settings, seed, X_WT):
                rows = np.minimum(np.arange(item.frame + 1, item.frame + 1 + K), demo.num_frames - 1)
                points = item.observation.points_W
                clouds.append(np.array(points[:: max(1, len(points) // MAX_QUERY_POINTS)]))
                targets.append(X_WT[rows])
                grips.append(np.clip(demo.gripper_targets[rows], 0.0, 1.0))
                done.append(labels[item.frame])
        self._clouds = clouds
        self._targets, self._grips, self._progress = np.stack(targets), np.stack(grips), np.asarray(done)
        if progress is not None:
            progress({"observations": len(clouds)})

    def reset(self, task_prompt: str, seed: int, skills: Sequence[str] = ()) -> None:
        return None

    def act(self, observation: PolicyObservation) -> PolicyStep:
        if self._targets is None:
            raise BadInputError("fake_policy: act before fit or load", "fit the policy on demonstrations, or load a saved one")
        if observation.num_points == 0:
            raise BadInputError("fake_policy: the observation has no points", "check the workspace box and the cameras")
        points = observation.points_W[:: max(1, observation.num_points // MAX_QUERY_POINTS)]
        k = int(np.argmin(_chamfer(points, self._clouds)))
        return PolicyStep(self._targets[k], self._grips[k], bool(self._progress[k] >= self.config.done_progress))

    def save(self, path: Path) -> None:
        if self._targets is None:
            raise BadInputError("fake_policy: nothing to save", "fit the policy first")
        buffer = io.BytesIO()
        sizes = np.array([len(c) for c in self._clouds])
        np.savez(buffer, clouds=np.concatenate(self._clouds), sizes=sizes, targets=self._targets, grips=self._grips,
                 progress=self._progress, horizon=np.array(self.config.horizon))
        Path(path).write_bytes(buffer.getvalue())

    def load(self, path: Path) -> None:
        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"fake_policy: no saved policy at {path}", "save one with save(path) after fit")
        with np.load(path, allow_pickle=False) as data:
            if int(data["horizon"]) != self.config.horizon:
                raise BadInputError(f"fake_policy: {path} was saved with horizon {int(data['horizon'])}, this one has {self.config.horizon}",
                                    "build the policy with the config it was saved with")
            self._clouds = np.split(data["clouds"], np.cumsum(data["sizes"])[:-1])
            self._targets, self._grips, self._progress = data["targets"].copy(), data["grips"].copy(), data["progress"].copy()


FAKE_POLICY = PluginSpec(
    kind=Kind.POLICY,
    name="fake_policy",
    factory=FakePolicy,
    config=FakePolicyConfig,
    summary="Test fake: the nearest training cloud's demonstrated next frames (no model).",
)
