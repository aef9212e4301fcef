"""GroundTruth checks its shapes; the sidecar files round-trip it."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.truthfile import load_truth, save_truth
from caster_core.types import GroundTruth


def truth(T: int = 5, M: int = 2) -> GroundTruth:
    poses = np.zeros((T, M, 7))
    poses[..., 3] = 1.0
    poses[:, 0, 0] = np.linspace(0.0, 0.1, T)
    hand = np.zeros((T, 7))
    hand[:, 3] = 1.0
    return GroundTruth(
        object_names=("a", "b")[:M], object_poses=poses, nominal_poses=poses * 0.5 + np.array([0, 0, 0, 0.5, 0, 0, 0]),
        hand_poses=hand, hand_visible=np.arange(T) % 2 == 0, error_flags={"teleport": np.arange(T) == 3},
        knobs={"teleport_rate": 0.2}, wrong_goal=True, metadata={"strategy": "place:a"},
    )


def test_round_trip(tmp_path) -> None:
    original = truth()
    files = save_truth(tmp_path, "seed_007", original)
    assert [f.name for f in files] == ["seed_007.truth.npz", "seed_007.truth.json"]
    back = load_truth(tmp_path, "seed_007")
    np.testing.assert_array_equal(back.object_poses, original.object_poses)
    np.testing.assert_array_equal(back.nominal_poses, original.nominal_poses)
    np.testing.assert_array_equal(back.hand_visible, original.hand_visible)
    np.testing.assert_array_equal(back.error_flags["teleport"], original.error_flags["teleport"])
    assert back.object_names == ("a", "b") and back.wrong_goal is True
    assert dict(back.knobs) == {"teleport_rate": 0.2} and back.metadata["strategy"] == "place:a"
    assert not back.object_poses.flags.writeable


def test_shapes_are_checked() -> None:
    good = truth()
    with pytest.raises(ValueError, match="object_poses"):
        GroundTruth(("a",), good.object_poses, good.nominal_poses, good.hand_poses, good.hand_visible, {}, {}, False)
    with pytest.raises(ValueError, match="hand_visible"):
        GroundTruth(good.object_names, good.object_poses, good.nominal_poses, good.hand_poses, np.ones(4, bool), {}, {}, False)
    with pytest.raises(ValueError, match="error_flags"):
        GroundTruth(good.object_names, good.object_poses, good.nominal_poses, good.hand_poses, good.hand_visible,
                    {"float": np.ones(2, bool)}, {}, False)
