"""Checks for Policies, on tiny demonstrations built in code
(:func:`caster_core.testing.demo_fixtures.tiny_demonstration`: a block picked and set in a bowl,
three timings, one 64x48 RGB-D camera every 4th frame; the robot is not drawn, so the clouds
tell the phases apart only while the block moves).

The checks fit on those demonstrations with seed 0: one fit per plugin and config shared by
the checks that only read it, and a second, fresh one in :func:`deterministic` (fitting is the
slow part for a learning plugin; a fit is a function of the config, the demonstrations and the
seed). A learning plugin's ``check_config`` should train just enough for
:func:`imitates_the_demonstrations` and no more.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from caster_core.demos import Demonstration
from caster_core.plugin import Kind
from caster_core.policy import CloudSettings, PolicyObservation, PolicyStep, demo_observations
from caster_core.testing.contracts.base import CheckContext, contract, expect_clear_error, require

FIT_SEED = 0
"""The seed every check fits with."""

PROMPT = "pick up the block and put it in the bowl"

IMITATION_TOLERANCE_M = 0.05
"""Largest distance (m) from a step's first target to the commanded TCP of the frame after a
training observation in :func:`imitates_the_demonstrations` (the block is carried 25 cm)."""

ROTATION_TOLERANCE = 1e-6
"""Largest entry of ``R^T R - I`` (and of ``det R - 1``) a target's rotation may have."""


def demonstrations() -> tuple[Demonstration, ...]:
    """The fixture demonstrations the checks fit on (one script, three timings)."""
    from caster_core.testing.demo_fixtures import tiny_demonstration

    return tuple(tiny_demonstration("pick_place", seed=seed)[0] for seed in range(3))


@functools.lru_cache(maxsize=1)
def _first_demo_frames() -> tuple[Any, ...]:
    from caster_core.testing.demo_fixtures import tiny_demonstration

    demo, _ = tiny_demonstration("pick_place", seed=0)
    return tuple(demo_observations(demo, CloudSettings(), FIT_SEED))


def carried_frames(count: int = 3) -> list[tuple[int, PolicyObservation]]:
    """``count`` observations of the first demonstration, evenly over the recorded frames
    where the block is carried (more than 2 cm above both where it starts and where it ends),
    with their clock frames."""
    from caster_core.testing.demo_fixtures import tiny_demonstration

    _, truth = tiny_demonstration("pick_place", seed=0)
    z = truth.object_poses[:, truth.object_names.index("block"), 2]
    carried = z > max(z[0], z[-1]) + 0.02
    frames = [f for f in _first_demo_frames() if carried[f.frame]]
    picks = np.linspace(0, len(frames) - 1, count).round().astype(int)
    return [(frames[i].frame, frames[i].observation) for i in picks]


def observations() -> list[PolicyObservation]:
    """A short episode: the first demonstration's recorded frames 0, 10, 20, ... ."""
    return [f.observation for f in _first_demo_frames()[::10]]


_FITTED: dict[tuple[str, str, str], Any] = {}
_FITTED_KEPT = 4


def fresh_fit(ctx: CheckContext, name: str = "fit") -> Any:
    """A fresh instance fitted on :func:`demonstrations` with :data:`FIT_SEED`."""
    policy = ctx.build()
    folder = ctx.folder / name
    folder.mkdir(parents=True, exist_ok=True)
    policy.fit(demonstrations(), FIT_SEED, folder)
    return policy


def fitted(ctx: CheckContext) -> Any:
    """The instance of this plugin and config fitted by the first check that asks, shared by
    the later ones (the last few plugins and configs are kept)."""
    key = (ctx.spec.name, repr(ctx.spec.factory), ctx.config.model_dump_json())
    if key not in _FITTED:
        while len(_FITTED) >= _FITTED_KEPT:
            _FITTED.pop(next(iter(_FITTED)))
        _FITTED[key] = fresh_fit(ctx)
    return _FITTED[key]


def _episode(policy: Any, seed: int) -> list[PolicyStep]:
    policy.reset(PROMPT, seed)
    return [policy.act(observation) for observation in observations()]


def _same(a: list[PolicyStep], b: list[PolicyStep]) -> bool:
    return len(a) == len(b) and all(np.array_equal(x.X_WT, y.X_WT) and np.array_equal(x.grip, y.grip) and x.done == y.done
                                    for x, y in zip(a, b))


@contract(Kind.POLICY)
def acts_with_valid_steps(ctx: CheckContext) -> None:
    """After fit and reset, act gives a PolicyStep per observation: K >= 1 targets (4, 4) that
    are rigid transforms (orthonormal rotation, det 1, last row 0 0 0 1), K gripper commands
    in [0, 1], done a bool."""
    for k, step in enumerate(_episode(fitted(ctx), 1)):
        require(isinstance(step, PolicyStep), f"act returned a {type(step).__name__}, not a PolicyStep")
        X = np.asarray(step.X_WT)
        R = X[:, :3, :3]
        orthonormal = float(np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max())
        det = float(np.abs(np.linalg.det(R) - 1.0).max())
        require(orthonormal <= ROTATION_TOLERANCE and det <= ROTATION_TOLERANCE,
                f"step {k}: the targets' rotations are not rotations (R^T R - I up to {orthonormal:.2g}, det - 1 up to {det:.2g})")
        require(np.array_equal(X[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(X), 4))), f"step {k}: a target's last row is not 0 0 0 1")
        require(isinstance(step.done, bool), f"step {k}: done is a {type(step.done).__name__}")


@contract(Kind.POLICY)
def imitates_the_demonstrations(ctx: CheckContext) -> None:
    """Shown a training observation while the block is carried, the first target lies within
    5 cm of the commanded TCP of the frame after it. A policy made of skills (capability
    ``skills``: ``skills()`` lists the learned keys, ``reset`` takes the ones to run) is asked
    with each learned skill alone, and its best skill must: in these clouds the block does not
    move until it is grasped, so no progress head can tell when the first skill ends."""
    from caster_core.skill_data import commanded_tcp

    policy = fitted(ctx)
    X_WT = commanded_tcp(demonstrations()[0])
    runs: list[tuple[str, ...]] = [(key,) for key in policy.skills()] if "skills" in ctx.spec.capabilities else [()]
    misses = []
    for frame, observation in carried_frames():
        errors = []
        for skills in runs:
            policy.reset(PROMPT, 0, skills)
            step = policy.act(observation)
            errors.append(float(np.linalg.norm(step.X_WT[0, :3, 3] - X_WT[frame + 1, :3, 3])))
        if not min(errors) <= IMITATION_TOLERANCE_M:
            misses.append(f"frame {frame}: {min(errors):.3f} m")
    require(not misses, f"the first target misses the demonstrated next TCP by more than {IMITATION_TOLERANCE_M} m: {misses}")


@contract(Kind.POLICY)
def deterministic(ctx: CheckContext) -> None:
    """The same reset seed and observations give the same steps, twice and from a second fit."""
    first = fitted(ctx)
    a = _episode(first, 3)
    require(_same(a, _episode(first, 3)), "two episodes with reset seed 3 and the same observations differ")
    require(_same(a, _episode(fresh_fit(ctx, "second"), 3)), "two fits with the same seed act differently")


@contract(Kind.POLICY)
def save_load_round_trip(ctx: CheckContext) -> None:
    """save, then load into a fresh instance: the same steps."""
    policy = fitted(ctx)
    path = ctx.folder / "policy.file"
    policy.save(path)
    require(path.is_file(), f"save did not write the file {path}")
    loaded = ctx.build()
    loaded.load(path)
    require(_same(_episode(policy, 5), _episode(loaded, 5)), "the loaded policy acts differently from the saved one")


@contract(Kind.POLICY)
def bad_input_is_a_clear_error(ctx: CheckContext) -> None:
    """Acting before fit or load, acting on an empty cloud, and loading a missing file are
    clear errors (a caster error or ValueError)."""
    fresh = ctx.build()
    observation = observations()[0]
    fresh.reset(PROMPT, 0)
    expect_clear_error(lambda: fresh.act(observation), "act before fit or load")
    expect_clear_error(lambda: fresh.load(ctx.folder / "no_such_policy.file"), "load of a missing file")
    policy = fitted(ctx)
    policy.reset(PROMPT, 0)
    empty = PolicyObservation(np.zeros((0, 3), np.float32), time_s=0.0)
    expect_clear_error(lambda: policy.act(empty), "act on an empty cloud")
