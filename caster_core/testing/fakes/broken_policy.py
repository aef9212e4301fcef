"""Deliberately broken fake policies: each breaks exactly one contract check (see
:data:`POLICY_INTENDED_FAILURES`)."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.demos import Demonstration
from caster_core.errors import BadInputError
from caster_core.plugin import PluginSpec
from caster_core.policy import PolicyObservation, PolicyStep
from caster_core.testing.fakes.policy import FAKE_POLICY, FakePolicy


class BrokenAveragedRotationPolicy(FakePolicy):
    """Smooths the targets by averaging each with the next one entry by entry, so the rotations
    are no longer rotations (the average of two rotation matrices is not one)."""

    def act(self, observation: PolicyObservation) -> PolicyStep:
        step = super().act(observation)
        X = np.asarray(step.X_WT)
        smooth = 0.5 * (X + np.concatenate([X[1:], X[-1:]]))
        smooth[:, :3, :3] += 1e-3 * np.eye(3)  # even where the two agree, a leftover blend weight
        return PolicyStep(smooth, step.grip, step.done)


class BrokenBlindPolicy(FakePolicy):
    """Ignores the cloud: always answers with the first training observation's targets."""

    def act(self, observation: PolicyObservation) -> PolicyStep:
        if self._targets is None or observation.num_points == 0:
            return super().act(observation)
        return PolicyStep(self._targets[0], self._grips[0], bool(self._progress[0] >= self.config.done_progress))


class BrokenUnseededFitPolicy(FakePolicy):
    """Thins each training cloud to a random 90 % of its points with an unseeded generator, so
    two fits of the same demonstrations differ."""

    def fit(self, demos: Sequence[Demonstration], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        super().fit(demos, seed, folder, progress)
        rng = np.random.default_rng()
        self._clouds = [c[np.sort(rng.choice(len(c), max(1, int(0.9 * len(c))), replace=False))] if len(c) else c
                        for c in self._clouds]


class BrokenFloat32SavePolicy(FakePolicy):
    """Saves the targets as float32 (the loaded policy's targets are rounded)."""

    def save(self, path: Path) -> None:
        super().save(path)
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data}
        arrays["targets"] = arrays["targets"].astype(np.float32)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        Path(path).write_bytes(buffer.getvalue())

    def load(self, path: Path) -> None:
        super().load(path)
        self._targets = np.asarray(self._targets, np.float64)


class BrokenUnfittedPolicy(FakePolicy):
    """Looks the nearest cloud up without checking that there are any (an IndexError before fit)."""

    def act(self, observation: PolicyObservation) -> PolicyStep:
        if self._targets is None:
            return PolicyStep(self._clouds[0], np.zeros(1))  # type: ignore[arg-type]
        if observation.num_points == 0:
            raise BadInputError("the observation has no points")
        return super().act(observation)


def _broken(name: str, factory: type, summary: str) -> PluginSpec:
    return PluginSpec(kind=FAKE_POLICY.kind, name=name, factory=factory, config=FAKE_POLICY.config,
                      summary=f"Broken on purpose: {summary}")


BROKEN_ROTATION_POLICY = _broken("broken_fake_policy_averaged_rotation", BrokenAveragedRotationPolicy, "targets whose rotations are not rotations.")
BROKEN_BLIND_POLICY = _broken("broken_fake_policy_blind", BrokenBlindPolicy, "ignores the cloud.")
BROKEN_UNSEEDED_FIT_POLICY = _broken("broken_fake_policy_unseeded_fit", BrokenUnseededFitPolicy, "an unseeded thinning of the training clouds.")
BROKEN_FLOAT32_SAVE_POLICY = _broken("broken_fake_policy_float32_save", BrokenFloat32SavePolicy, "saves the targets as float32.")
BROKEN_UNFITTED_POLICY = _broken("broken_fake_policy_unfitted", BrokenUnfittedPolicy, "an IndexError when acting before fit.")

POLICY_INTENDED_FAILURES: dict[str, str] = {
    BROKEN_ROTATION_POLICY.name: "policy.acts_with_valid_steps",
    BROKEN_BLIND_POLICY.name: "policy.imitates_the_demonstrations",
    BROKEN_UNSEEDED_FIT_POLICY.name: "policy.deterministic",
    BROKEN_FLOAT32_SAVE_POLICY.name: "policy.save_load_round_trip",
    BROKEN_UNFITTED_POLICY.name: "policy.bad_input_is_a_clear_error",
}
"""Broken fake policy's spec name -> the one check it must fail."""

BROKEN_POLICY_SPECS: tuple[PluginSpec, ...] = (
    BROKEN_ROTATION_POLICY, BROKEN_BLIND_POLICY, BROKEN_UNSEEDED_FIT_POLICY, BROKEN_FLOAT32_SAVE_POLICY, BROKEN_UNFITTED_POLICY,
)
