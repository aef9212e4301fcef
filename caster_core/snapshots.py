"""The byte format of a simulator snapshot (``Simulator.snapshot`` / ``restore``), shared by
every twin: an ``.npz`` archive of the format version, the scene (JSON), the simulator's
config (JSON) and the engine's state vector ``(N,)``. A snapshot restores only into a
simulator of the same engine and config; the scene travels with it, so restoring reloads it
when needed.
"""

from __future__ import annotations

import io

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.scene import SceneSpec
from caster_core.specs import PluginConfig

__all__ = ["SNAPSHOT_FORMAT", "pack_snapshot", "unpack_snapshot"]

SNAPSHOT_FORMAT = 1


def pack_snapshot(scene: SceneSpec, config: PluginConfig, state: NDArray[np.float64]) -> bytes:
    """The snapshot bytes of ``state`` ``(N,)`` of a simulator with ``config`` holding ``scene``."""
    buffer = io.BytesIO()
    np.savez(
        buffer,
        format=np.array(SNAPSHOT_FORMAT),
        scene=np.frombuffer(scene.model_dump_json().encode(), np.uint8),
        config=np.frombuffer(config.model_dump_json().encode(), np.uint8),
        state=np.asarray(state, np.float64),
    )
    return buffer.getvalue()


def unpack_snapshot(data: bytes, engine: str, config: PluginConfig) -> tuple[SceneSpec, NDArray[np.float64]]:
    """The scene and state vector of a snapshot taken by simulator ``engine`` (its name, for
    the messages) with ``config``; :class:`BadInputError` for bytes that are not a snapshot,
    another format version or another config."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            version = int(archive["format"])
            scene_json = archive["scene"].tobytes().decode()
            config_json = archive["config"].tobytes().decode()
            vector = archive["state"].copy()
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BadInputError(f"not a {engine} simulator snapshot: {type(exc).__name__}: {exc}") from exc
    if version != SNAPSHOT_FORMAT:
        raise BadInputError(f"snapshot format {version} is not {SNAPSHOT_FORMAT}", "take the snapshot with this version")
    if config_json != config.model_dump_json():
        raise BadInputError(
            f"the snapshot comes from a {engine} simulator with another config",
            "restore it into a simulator built with the same config",
        )
    return SceneSpec.model_validate_json(scene_json), vector
