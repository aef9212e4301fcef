"""One video tracked once per process, whoever asks.

A run often tracks the same video twice with the same tracker: the ``predicate`` validator
tracks every video to judge it, and the tracker stage tracks the kept ones to transfer them.
:func:`track` runs a tracker through a small process-wide memo, so the second ask gets the
first one's tracks. The key is the tracker plugin's name and its validated config (as JSON),
the *identity* of the ``Video`` and ``Observation`` objects (held by weak reference: a new
object, e.g. a video with estimated depth, is a new key), and the task (as JSON). Trackers are
deterministic for a given config (the Tracker contract), so a hit returns what a second call
would compute.
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

from caster_core.plugin import PluginConfig
from caster_core.specs import TaskSpec
from caster_core.types import ObjectTrack, Observation, Video

__all__ = ["MEMO_SIZE", "clear", "track"]

MEMO_SIZE = 64
"""Most videos remembered (tracks are small: ``T x 7`` floats per object)."""

_Key = tuple[str, str, int, int, str]
_memo: OrderedDict[_Key, tuple[weakref.ref[Video], weakref.ref[Observation], Mapping[str, ObjectTrack]]] = OrderedDict()
_lock = threading.Lock()


def track(tracker: Any, name: str, config: PluginConfig, video: Video,
          observation: Observation, task: TaskSpec) -> Mapping[str, ObjectTrack]:
    """``tracker.track(video, observation, task)``, or the tracks an earlier call with the same
    plugin ``name``, validated ``config``, video, observation and task returned."""
    key = (name, config.model_dump_json(), id(video), id(observation), task.model_dump_json())
    with _lock:
        hit = _memo.get(key)
        if hit is not None and hit[0]() is video and hit[1]() is observation:
            _memo.move_to_end(key)
            return dict(hit[2])
    tracks = tracker.track(video, observation, task)
    with _lock:
        _memo[key] = (weakref.ref(video), weakref.ref(observation), tracks)
        while len(_memo) > MEMO_SIZE:
            _memo.popitem(last=False)
    return dict(tracks)


def clear() -> None:
    """Forget every remembered track."""
    with _lock:
        _memo.clear()
