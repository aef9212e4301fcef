"""A fake video-language model for the ``vlm`` segmenter's checks and tests: a
:class:`~caster_core.testing.chat_server.FakeChatEndpoint` whose answers are read off the
request's text alone (it never looks at the pictures), so the same request always gets the
same answer. Never a model.

- A proposal (the reply format asks for ``"skills"``): the signal lines
  ``mm:ss gripper=0.050 m torque=1.23 N m`` are read; a run of lines whose width is well
  below the widest (and above 3 mm) is a hold: a ``pick`` up to its first line, a ``place``
  from there to the first line after it; the first pick starts with the window, the last
  place ends with it.
- A refinement (``"time_s"``): the first full-rate line from which the width stays within
  1 mm of its last value.
- An entity question (``"entities"``): a pick takes the object whose start position is
  nearest the TCP where the fingers closed on something; a place takes the object the prompt
  says was picked up, and the other object nearest the TCP where the fingers opened, as the
  anchor.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from caster_core.testing.chat_server import FakeChatEndpoint, request_text, shared_endpoint

__all__ = ["fake_vlm_answer", "shared_fake_vlm"]

_CLOCK = r"(\d+):(\d+(?:\.\d+)?)"
_SIGNAL = re.compile(_CLOCK + r" gripper=([0-9.]+) m torque=(-?[0-9.]+) N m")
_OBJECT = re.compile(r"^- ([^:]+): .*?at the start at \((-?[0-9.]+), (-?[0-9.]+), (-?[0-9.]+)\) m", re.M)
_EVENT = re.compile(_CLOCK + r" the fingers (closed on something|closed on nothing|opened).*?TCP at \((-?[0-9.]+), (-?[0-9.]+), (-?[0-9.]+)\) m")
_HELD = re.compile(r"picked up: ([^\s.]+)\.")
_SKILL = re.compile(r"the skill '([^']+)'")


def _signals(text: str) -> list[tuple[float, float]]:
    return [(60 * float(m) + float(s), float(w)) for m, s, w, _ in _SIGNAL.findall(text)]


def _proposal(text: str) -> str:
    lines = _signals(text)
    if not lines:
        raise ValueError("the proposal lists no signal lines")
    times = [t for t, _ in lines]
    widest = max(w for _, w in lines)
    held = [0.003 < w < widest - 0.01 for _, w in lines]
    skills: list[dict[str, Any]] = []
    start = times[0]
    k = 0
    while k < len(lines):
        if not held[k]:
            k += 1
            continue
        grasp = times[k]
        while k < len(lines) and held[k]:
            k += 1
        release = times[k] if k < len(lines) else times[-1]
        if grasp > start:
            skills.append({"name": "pick", "start_s": start, "end_s": grasp})
        if release > grasp:
            skills.append({"name": "place", "start_s": grasp, "end_s": release})
        start = release
    if skills and skills[-1]["name"] == "place":
        skills[-1]["end_s"] = times[-1]
    return json.dumps({"skills": skills})


def _refinement(text: str) -> str:
    lines = _signals(text)
    if not lines:
        raise ValueError("the refinement lists no signal lines")
    final = lines[-1][1]
    settled = len(lines) - 1
    while settled > 0 and abs(lines[settled - 1][1] - final) <= 0.001:
        settled -= 1
    return json.dumps({"time_s": round(lines[settled][0], 3)})


def _entities(text: str) -> str:
    objects = {name.strip(): np.array([float(x), float(y), float(z)]) for name, x, y, z in _OBJECT.findall(text)}
    if not objects:
        raise ValueError("the entity question lists no objects with positions")
    events = [(what, np.array([float(x), float(y), float(z)])) for _, _, what, x, y, z in _EVENT.findall(text)]
    skill = _SKILL.search(text)
    held = _HELD.search(text)

    def nearest(point: np.ndarray, names: list[str]) -> str:
        return min(sorted(names), key=lambda n: float(np.linalg.norm(objects[n] - point)))

    if skill is not None and skill.group(1) == "place" and held is not None and held.group(1) in objects:
        name = held.group(1)
        opened = [p for what, p in events if what == "opened"]
        where = opened[0] if opened else (events[-1][1] if events else objects[name])
        others = [n for n in objects if n != name] or [name]
        target = nearest(where, others)
        return json.dumps({"entities": [name, target], "anchor": target})
    closed = [p for what, p in events if what == "closed on something"]
    where = closed[-1] if closed else (events[-1][1] if events else np.zeros(3))
    name = nearest(where, list(objects))
    return json.dumps({"entities": [name], "anchor": name})


def fake_vlm_answer(body: dict[str, Any]) -> str:
    """The fake model's answer to a request of the ``vlm`` segmenter (module docstring); a
    correction is answered like the question it corrects."""
    text = request_text({"messages": body.get("messages", [])[:1]})
    if '"skills"' in text:
        return _proposal(text)
    if '"time_s"' in text:
        return _refinement(text)
    if '"entities"' in text:
        return _entities(text)
    raise ValueError("not a request of the vlm temporal segmenter")


def shared_fake_vlm() -> FakeChatEndpoint:
    """One fake model per process, started on first use (the contract checks share it)."""
    return shared_endpoint("fake-vlm-temporal-endpoint", lambda: FakeChatEndpoint(fake_vlm_answer, name="fake-vlm-temporal-endpoint"))
