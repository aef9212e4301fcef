"""The shared snapshot codec: round trip, and clear errors for foreign bytes, another format or
another config."""

from __future__ import annotations

import io

import numpy as np
import pytest
from pydantic import Field

from caster_core.errors import BadInputError
from caster_core.snapshots import pack_snapshot, unpack_snapshot
from caster_core.specs import PluginConfig
from caster_core.testing.fixtures import tiny_task


class Config(PluginConfig):
    stiffness: float = Field(default=1.0, description="Some engine setting.")


def test_round_trip_keeps_scene_and_state() -> None:
    scene = tiny_task().scene
    state = np.linspace(-1.0, 1.0, 17)
    back_scene, back_state = unpack_snapshot(pack_snapshot(scene, Config(), state), "fake", Config())
    assert back_scene == scene
    np.testing.assert_array_equal(back_state, state)


def test_foreign_bytes_other_config_and_other_format_are_clear_errors() -> None:
    data = pack_snapshot(tiny_task().scene, Config(), np.zeros(3))
    with pytest.raises(BadInputError, match="not a fake simulator snapshot"):
        unpack_snapshot(b"not a snapshot", "fake", Config())
    with pytest.raises(BadInputError, match="another config"):
        unpack_snapshot(data, "fake", Config(stiffness=2.0))
    with np.load(io.BytesIO(data)) as archive:
        fields = dict(archive)
    fields["format"] = np.array(99)
    buffer = io.BytesIO()
    np.savez(buffer, **fields)
    with pytest.raises(BadInputError, match="snapshot format 99"):
        unpack_snapshot(buffer.getvalue(), "fake", Config())
