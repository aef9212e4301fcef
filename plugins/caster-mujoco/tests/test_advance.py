"""Capability closed_loop: advance keeps its end state and pieces step as one rollout would."""

from __future__ import annotations

import numpy as np

from caster_core.testing.fixtures import tiny_scene

FPS = 24.0


def _wiggle(simulator, frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001 - a MujocoSimulator
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / FPS
    q = simulator.built.robot.home + rng.uniform(-0.4, 0.4, size=(1, simulator.num_joints)) * np.sin(2.0 * np.pi * t)[:, None]
    g = (np.arange(frames) > frames // 2).astype(float)
    return q, g


def test_pieces_of_any_length_are_one_rollout_bit_for_bit(make_simulator) -> None:
    whole, pieces = make_simulator(tiny_scene()), make_simulator(tiny_scene())
    q, g = _wiggle(whole, 31)
    expected = whole.rollout(q[None], g[None], FPS)
    got, start = [], 0
    for length in (1, 7, 3, 11, 9):  # 24 fps at 2 ms: frames of 20 and 21 physics steps
        got.append(pieces.advance(q[start:start + length], g[start:start + length], FPS))
        start += length
    for name in ("object_poses", "ee_poses", "joint_positions"):
        assert np.array_equal(np.concatenate([getattr(p, name) for p in got], axis=1), getattr(expected, name)), name
    assert not any(p.unstable[0] for p in got)


def test_advance_returns_the_rollout_of_its_targets_and_keeps_the_end(make_simulator) -> None:
    twin, other = make_simulator(tiny_scene()), make_simulator(tiny_scene())
    q, g = _wiggle(twin, 12, seed=1)
    before = twin.render("front")
    rollout = other.rollout(q[None], g[None], FPS)
    piece = twin.advance(q, g, FPS)
    for name in ("object_poses", "ee_poses", "joint_positions", "peak_contact_force_n", "joint_limit_margin"):
        assert np.array_equal(getattr(piece, name), getattr(rollout, name)), name
    assert not np.array_equal(twin.render("front").depth, before.depth)  # the arm stands elsewhere now
    restored = make_simulator(tiny_scene())
    restored.restore(twin.snapshot())
    a = twin.advance(q[::-1], g[::-1], FPS)
    b = restored.advance(q[::-1], g[::-1], FPS)
    assert np.array_equal(a.ee_poses, b.ee_poses) and np.array_equal(a.object_poses, b.object_poses)


def test_a_diverging_piece_leaves_the_state(make_simulator) -> None:
    twin = make_simulator(tiny_scene())
    state = twin.snapshot()
    q, g = _wiggle(twin, 6)
    q[3, 0] = np.nan
    assert twin.advance(q, g, FPS).unstable.tolist() == [True]
    assert twin.snapshot() == state
