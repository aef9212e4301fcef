import numpy as np
import pytest

from caster_core.types import (
    Bounds,
    Evaluation,
    FeatureReference,
    ObjectTrack,
    Relation,
    RolloutBatch,
    Verdict,
    Video,
)


def test_video_checks_shapes_and_freezes_arrays():
    frames = np.zeros((5, 4, 6, 3), dtype=np.uint8)
    video = Video(frames=frames, fps=10.0, depth=np.ones((5, 4, 6)), provenance={"seed": 1})
    assert video.num_frames == 5 and video.size == (6, 4) and video.duration_s == 0.5
    assert video.depth.dtype == np.float32
    with pytest.raises(ValueError):
        video.frames[0, 0, 0, 0] = 1
    with pytest.raises(TypeError):
        video.provenance["seed"] = 2  # type: ignore[index]
    with pytest.raises(ValueError, match="depth"):
        Video(frames=frames, fps=10.0, depth=np.ones((5, 4, 5)))
    with pytest.raises(ValueError, match="fps"):
        Video(frames=frames, fps=0.0)


def test_video_copies_what_its_maker_may_still_change_and_takes_what_was_handed_over():
    frames = np.zeros((5, 4, 6, 3), dtype=np.uint8)
    copied = Video(frames=frames, fps=10.0)
    frames[0] = 7  # the maker's array is still writable: the video kept its own copy
    assert not np.shares_memory(copied.frames, frames) and copied.frames.max() == 0
    view = frames[:, ::-1]
    view.setflags(write=False)  # read-only, but a view of memory the maker can still write
    assert not np.shares_memory(Video(frames=view, fps=10.0).frames, frames)
    frames.setflags(write=False)  # handed over: read-only and owning its memory
    assert Video(frames=frames, fps=10.0).frames is frames
    depth = np.ones((5, 4, 6), dtype=np.float64)
    depth.setflags(write=False)
    assert Video(frames=frames, fps=10.0, depth=depth).depth.dtype == np.float32  # another dtype is still converted


def test_track_requires_unit_quaternions():
    poses = np.tile([0, 0, 0, 1.0, 0, 0, 0], (3, 1))
    ObjectTrack(poses_W=poses, visibility=np.ones(3, bool), confidence=np.ones(3))
    bad = poses.copy()
    bad[1, 3] = 2.0
    with pytest.raises(ValueError, match="unit quaternions"):
        ObjectTrack(poses_W=bad, visibility=np.ones(3, bool), confidence=np.ones(3))


def test_verdict_and_relation_validate():
    with pytest.raises(ValueError):
        Verdict(score=1.5, passed=True)
    with pytest.raises(ValueError, match="unknown relation dimensions"):
        Relation("a", "b", ("x", "roll"))
    assert FeatureReference(np.zeros((4, 2)), np.ones(4), (Relation("a"),)).relations[0].context is None


def test_rollout_batch_shapes():
    B, T, M, J = 2, 3, 4, 7
    RolloutBatch(tuple("abcd"), np.zeros((B, T, M, 7)), np.zeros((B, T, 7)), np.zeros((B, T, J)),
                 np.zeros((B, M)), np.zeros(B), np.zeros(B, bool))
    with pytest.raises(ValueError, match="peak_contact_force_n"):
        RolloutBatch(tuple("abcd"), np.zeros((B, T, M, 7)), np.zeros((B, T, 7)), np.zeros((B, T, J)),
                     np.zeros((B, M - 1)), np.zeros(B), np.zeros(B, bool))


def test_evaluation_feasibility_and_nan_costs():
    evaluation = Evaluation(costs=np.array([1.0, np.nan, 2.0]), violations=np.array([[0.0], [0.0], [0.5]]))
    assert evaluation.feasible.tolist() == [True, False, False]
    assert evaluation.total_violation[1] == np.inf
    assert Evaluation(costs=np.ones(2), violations=np.zeros(0)).violations.shape == (2, 0)
    with pytest.raises(ValueError):
        Evaluation(costs=np.ones(2), violations=-np.ones((2, 1)))


def test_bounds():
    bounds = Bounds(lower=np.zeros(3), upper=np.ones(3))
    assert bounds.dimension == 3 and bounds.contains(np.full(3, 0.5)) and not bounds.contains(np.full(3, 2.0))
    with pytest.raises(ValueError):
        Bounds(lower=np.ones(2), upper=np.zeros(2))
