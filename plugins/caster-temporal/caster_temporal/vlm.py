"""The ``vlm`` TemporalSegmenter: a video-language model proposes the skills, the signals refine them.

Over an OpenAI-compatible chat endpoint (:class:`caster_core.chat.ChatClient`; answers kept
and reused in ``answers_dir`` or the run's answers folder), in four stages:

(a) **Proposal.** The demonstration is cut into windows of ``window_s`` overlapping by
    ``window_overlap_s``. Per window, ``num_samples`` requests each show one camera's frames at
    ``frames_per_s`` as base64 JPEG image parts and the signals at the same times as lines
    ``mm:ss gripper=0.080 m torque=1.23 N m`` (finger distance; mean |tau| over the joints,
    smoothed), and ask for ``{"skills": [{"name", "start_s", "end_s"}]}`` with names from
    ``skill_names``.
(b) **Aggregation.** Every clock frame takes the skill most proposals covering it give it
    (no skill counts too), each vote weighted by how central the frame is in its window
    (1 at the centre, 0.5 at the edges). Runs of one skill become segments; runs shorter than
    ``min_segment_s`` are dropped and same-skill runs that close joined. With ``cover_clock``
    (the default) the gaps close: each skill starts where the previous one ended, the first at
    frame 0, and the last runs to the end (the convention of ``contact`` and of the recorded
    truth).
(c) **Refinement.** Each boundary moves to the nearest settled grasp (after a ``pick``) or
    settled release (after a ``place``) of the gripper signals within ``refine_window_s``
    (:mod:`caster_temporal.signals`, the same reading as ``contact``); or, with
    ``refine: model``, the model is asked again with the full-rate signal lines around it.
(d) **Entities.** Per segment, one request with up to ``entity_frames`` of its frames, the
    given objects (name, description, initial position), what the previous pick took, and the
    gripper's closings and openings inside it (and 0.5 s either side) with the TCP position, asks
    ``{"entities": [...], "anchor": "..."}``; the anchor is put last.

An answer that cannot be used (no JSON, unknown names, bad times) is given back to the model
with what is wrong, ``corrections`` times; then it is an error naming the stage.
"""

from __future__ import annotations

import base64
import contextlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from caster_core.chat import ChatClient, answers_in, extract_json_object, reply_content
from caster_core.demos import CameraStream, Demonstration, SkillSegment
from caster_core.errors import BadInputError, CasterError
from caster_core.scene import initial_poses
from caster_temporal.signals import GripperAction, check_signals, gripper_actions, open_width, torque_scalar
from caster_temporal.specs import VLMTemporalConfig

__all__ = [
    "ENTITY_REPLY", "PROPOSAL_REPLY", "REFINE_REPLY", "VLMTemporalSegmenter", "clock_text", "encode_jpeg",
    "parse_entities", "parse_skills", "parse_time", "signal_lines",
]

WHO = "temporal_segmenter 'vlm'"
EVENT_MARGIN_S = 0.5
"""The entity question lists the gripper events of its segment and this long (s) on either side."""
F = NDArray[np.float64]
T_ = TypeVar("T_")

PROPOSAL_REPLY = (
    "Answer with only a JSON object of this form and nothing else: "
    '{"skills": [{"name": "<skill>", "start_s": <seconds>, "end_s": <seconds>}]} '
    '(in time order; {"skills": []} when the robot handles no object).'
)
REFINE_REPLY = 'Answer with only a JSON object of this form and nothing else: {"time_s": <seconds>}'
ENTITY_REPLY = (
    "Answer with only a JSON object of this form and nothing else: "
    '{"entities": ["<object name>", ...], "anchor": "<one of the entities>"}'
)


# --- text -----------------------------------------------------------------------------------------


def clock_text(seconds: float, decimals: int = 0) -> str:
    """``mm:ss`` (or ``mm:ss.ss`` with ``decimals``) of a time in seconds."""
    seconds = max(0.0, float(seconds))
    minutes = int(seconds // 60)
    rest = seconds - 60 * minutes
    if decimals == 0:
        rest = round(rest)
        if rest == 60:
            minutes, rest = minutes + 1, 0
        return f"{minutes:02d}:{int(rest):02d}"
    return f"{minutes:02d}:{rest:0{3 + decimals}.{decimals}f}"


def parse_time(value: Any) -> float:
    """Seconds from a number or an ``mm:ss(.s)`` / ``ss`` string; ``ValueError`` otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"{value!r} is not a time")
    if isinstance(value, (int, float)):
        seconds = float(value)
    elif isinstance(value, str):
        parts = value.strip().split(":")
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"{value!r} is not a time in seconds or mm:ss") from None
        if len(numbers) > 3:
            raise ValueError(f"{value!r} is not a time in seconds or mm:ss")
        seconds = sum(n * 60 ** (len(numbers) - 1 - k) for k, n in enumerate(numbers))
    else:
        raise ValueError(f"{value!r} is not a time")
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{value!r} is not a time")
    return seconds


def signal_lines(demo: Demonstration, frames: Sequence[int], torque: F, decimals: int = 0) -> str:
    """One line ``mm:ss gripper=0.080 m torque=1.23 N m`` per clock frame."""
    return "\n".join(f"{clock_text(f / demo.fps, decimals)} gripper={demo.gripper_width[f]:.3f} m torque={torque[f]:.2f} N m"
                     for f in frames)


def encode_jpeg(frame: NDArray[np.uint8], longest_side_px: int, quality: int) -> str:
    """An RGB frame as base64 JPEG, shrunk (keeping its aspect) to at most ``longest_side_px``."""
    import cv2

    height, width = frame.shape[:2]
    scale = longest_side_px / max(height, width)
    if scale < 1.0:
        frame = cv2.resize(frame, (max(1, round(width * scale)), max(1, round(height * scale))), interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise BadInputError(f"{WHO}: could not JPEG-encode a frame of shape {frame.shape}", "check the demonstration's camera frames")
    return base64.b64encode(data.tobytes()).decode("ascii")


# --- parsing ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Proposal:
    """One answer of stage (a): its window ``[start, stop)`` in clock frames and its skills
    ``(name, start frame, end frame)``."""

    start: int
    stop: int
    skills: tuple[tuple[str, int, int], ...]


def parse_skills(text: str, skill_names: Sequence[str], duration_s: float) -> list[tuple[str, float, float]]:
    """``(name, start_s, end_s)`` per skill of a proposal; ``ValueError`` says what is wrong."""
    found = extract_json_object(text)
    if found is None:
        raise ValueError("the answer holds no JSON object")
    items = found.get("skills")
    if not isinstance(items, list):
        raise ValueError('the JSON object has no list "skills"')
    skills = []
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f"skills[{k}] is not an object")
        name = item.get("name")
        if name not in skill_names:
            raise ValueError(f"skills[{k}].name {name!r} is not one of {list(skill_names)}")
        try:
            start, end = parse_time(item.get("start_s")), parse_time(item.get("end_s"))
        except ValueError as exc:
            raise ValueError(f"skills[{k}]: start_s and end_s must be times in seconds ({exc})") from None
        if end < start:
            raise ValueError(f"skills[{k}] ends ({end:g} s) before it starts ({start:g} s)")
        start, end = min(start, duration_s), min(end, duration_s)
        if end > start:  # an empty skill (or one past the end) says nothing: dropped
            skills.append((str(name), start, end))
    return skills


def parse_entities(text: str, objects: Mapping[str, str], skill: str) -> tuple[tuple[str, ...], str]:
    """``(entities, anchor)`` of an entity answer, the anchor last; ``ValueError`` says what is wrong."""
    found = extract_json_object(text)
    if found is None:
        raise ValueError("the answer holds no JSON object")
    entities, anchor = found.get("entities"), found.get("anchor")
    if not isinstance(entities, list) or not entities or not all(isinstance(e, str) for e in entities):
        raise ValueError('the JSON object has no non-empty list of names "entities"')
    unknown = [e for e in entities if e not in objects]
    if unknown:
        raise ValueError(f"entities {unknown} are not among the objects {sorted(objects)}")
    if len(set(entities)) != len(entities):
        raise ValueError(f"entities {entities} name an object twice")
    if anchor is None and len(entities) == 1:
        anchor = entities[0]
    if anchor not in entities:
        raise ValueError(f"anchor {anchor!r} is not one of the entities {entities}")
    if skill == "place" and len(entities) < 2:
        raise ValueError("a place involves the object held and the object it is put on: give both")
    return tuple([e for e in entities if e != anchor] + [anchor]), str(anchor)


# --- the segmenter ------------------------------------------------------------------------------------


class VLMTemporalSegmenter:
    """Skills of a demonstration from a video-language model (module docstring)."""

    def __init__(self, config: VLMTemporalConfig) -> None:
        self.config = config
        self._client = ChatClient(
            WHO, config.base_url, api_key_env=config.api_key_env, timeout_s=config.timeout_s, retries=config.retries,
            retry_delay_s=config.retry_delay_s,
            malformed_hint=(f"the model at {config.base_url} did not answer in the asked format: raise max_tokens, "
                            "set json_response_format: true if the server supports it, or adjust the prompts"),
        )

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        check_signals(demo, WHO)
        camera = self._camera(demo)
        torque = torque_scalar(demo.joint_torques, demo.fps, self.config.torque_smoothing_s)
        actions = gripper_actions(demo, self.config)
        with self._answers():
            proposals = [self._propose(demo, camera, torque, objects, start, stop, k)
                         for start, stop in self.windows(demo) for k in range(self.config.num_samples)]
            runs = self.aggregate(demo, proposals)
            runs = self._refine(demo, torque, actions, runs)
            return self._name(demo, camera, objects, actions, runs)

    @contextlib.contextmanager
    def _answers(self) -> Iterator[None]:
        if self.config.answers_dir is None:
            yield
            return
        with answers_in(Path(self.config.answers_dir)):
            yield

    def _camera(self, demo: Demonstration) -> CameraStream:
        return demo.camera(self.config.camera) if self.config.camera is not None else demo.cameras[0]

    def windows(self, demo: Demonstration) -> list[tuple[int, int]]:
        """Proposal windows ``[start, stop)`` in clock frames, covering the clock."""
        T, fps = demo.num_frames, demo.fps
        length = max(1, int(round(self.config.window_s * fps)))
        step = max(1, int(round((self.config.window_s - self.config.window_overlap_s) * fps)))
        if T <= length:
            return [(0, T)]
        starts = list(range(0, T - length, step)) + [T - length]
        return sorted({(s, s + length) for s in starts})

    def _sample_frames(self, demo: Demonstration, start: int, stop: int) -> list[int]:
        step = demo.fps / self.config.frames_per_s
        return sorted({min(stop - 1, int(round(start + k * step))) for k in range(int(math.floor((stop - 1 - start) / step)) + 1)})

    def _images(self, camera: CameraStream, frames: Sequence[int]) -> list[dict[str, Any]]:
        positions = sorted({camera.nearest(f) for f in frames})
        return [{"type": "image_url", "image_url": {"url": "data:image/jpeg;base64,"
                 + encode_jpeg(camera.rgb[p], self.config.frame_size_px, self.config.jpeg_quality)}} for p in positions]

    def _body(self, content: list[dict[str, Any]], history: list[dict[str, Any]], seed: int) -> dict[str, Any]:
        config = self.config
        body: dict[str, Any] = {"model": config.model, "messages": [{"role": "user", "content": content}, *history],
                                "temperature": config.temperature, "seed": seed, "max_tokens": config.max_tokens, "stream": False}
        if config.json_response_format:
            body["response_format"] = {"type": "json_object"}
        return body

    def _ask(self, what: str, content: list[dict[str, Any]], reply: str, parse: Callable[[str], T_], seed: int) -> T_:
        """Ask, giving an unusable answer back ``corrections`` times; a CasterError after that."""
        content = [*content[:-1], {"type": "text", "text": content[-1]["text"] + "\n\n" + reply}]
        history: list[dict[str, Any]] = []
        problem = ""
        for _ in range(self.config.corrections + 1):
            text = self._client.ask(self._body(content, history, seed), lambda payload: reply_content(payload)[0])
            try:
                return parse(text)
            except ValueError as exc:
                problem = str(exc)
            history += [{"role": "assistant", "content": text},
                        {"role": "user", "content": f"That answer cannot be used: {problem}. Answer again. {reply}"}]
        raise CasterError(
            f"{WHO}: no usable answer on {what} after {self.config.corrections + 1} tries: {problem}",
            "try another model, raise corrections or max_tokens, or adjust the prompt",
        )

    # (a) proposals

    def _propose(self, demo: Demonstration, camera: CameraStream, torque: F, objects: Mapping[str, str],
                 start: int, stop: int, sample: int) -> Proposal:
        frames = self._sample_frames(demo, start, stop)
        text = self.config.proposal_prompt.format(
            start=clock_text(start / demo.fps), end=clock_text((stop - 1) / demo.fps), step_s=1.0 / self.config.frames_per_s,
            open_width_m=open_width(demo.gripper_width, self.config.open_width_m), signals=signal_lines(demo, frames, torque),
            goal=demo.goal, objects=_object_lines(demo, objects, positions=False), skills=", ".join(self.config.skill_names),
        )
        duration_s = (demo.num_frames - 1) / demo.fps
        what = f"the skills of {clock_text(start / demo.fps)}-{clock_text((stop - 1) / demo.fps)}"
        skills = self._ask(what, [*self._images(camera, frames), {"type": "text", "text": text}], PROPOSAL_REPLY,
                           lambda t: parse_skills(t, self.config.skill_names, duration_s), self.config.seed + sample)
        in_frames = []
        for name, a, b in skills:
            first, last = max(start, int(round(a * demo.fps))), min(stop, int(round(b * demo.fps)))
            if last >= stop - 1 and stop == demo.num_frames:
                last = demo.num_frames
            if last > first:
                in_frames.append((name, first, last))
        return Proposal(start, stop, tuple(in_frames))

    # (b) aggregation

    def aggregate(self, demo: Demonstration, proposals: Sequence[Proposal]) -> list[tuple[str, int, int]]:
        """Runs ``(name, start, end)`` of the frame-wise weighted vote over ``proposals``."""
        T = demo.num_frames
        labels = ["", *self.config.skill_names]
        votes = np.zeros((T, len(labels)))
        for proposal in proposals:
            frames = np.arange(proposal.start, proposal.stop)
            centre, half = 0.5 * (proposal.start + proposal.stop - 1), max(0.5 * (proposal.stop - proposal.start), 1.0)
            weight = 0.5 + 0.5 * (1.0 - np.abs(frames - centre) / half)
            label = np.zeros(T, int)
            for name, first, last in proposal.skills:
                label[first:last] = labels.index(name)
            votes[frames, label[frames]] += weight
        winner = np.argmax(votes, axis=1)  # ties go to the earlier label: no skill first
        runs = _runs(winner)
        shortest = int(round(self.config.min_segment_s * demo.fps))
        runs = [(k, a, b) for k, a, b in runs if k != 0 and b - a >= max(shortest, 1)]
        joined: list[tuple[int, int, int]] = []
        for k, a, b in runs:
            if joined and joined[-1][0] == k and a - joined[-1][2] <= shortest:
                joined[-1] = (k, joined[-1][1], b)
            else:
                joined.append((k, a, b))
        if self.config.cover_clock and joined:
            starts = [0] + [b for _, _, b in joined[:-1]]
            joined = [(k, first, b) for (k, _, b), first in zip(joined, starts, strict=True)]
            joined[-1] = (joined[-1][0], joined[-1][1], T)
        return [(labels[k], a, b) for k, a, b in joined]

    # (c) refinement

    def _refine(self, demo: Demonstration, torque: F, actions: Sequence[GripperAction],
                runs: list[tuple[str, int, int]]) -> list[tuple[str, int, int]]:
        if self.config.refine == "none" or not runs:
            return runs
        window = int(round(self.config.refine_window_s * demo.fps))
        held = [a for a in actions if a.held]
        T = demo.num_frames
        edges = []  # (frame, skill before, skill after) for each end of a run
        for k, (name, _, end) in enumerate(runs):
            after = runs[k + 1][0] if k + 1 < len(runs) and runs[k + 1][1] == end else ""
            edges.append((end, name, after))
        moved: dict[int, int] = {}
        for end, before, after in edges:
            if end >= T:
                continue
            if self.config.refine == "signals":
                moved[end] = _snap(end, before, held, window)
            else:
                moved[end] = self._ask_time(demo, torque, end, before, after, window)
        out: list[tuple[str, int, int]] = []
        previous_end = 0
        for name, start, end in runs:
            start, end = max(moved.get(start, start), previous_end), moved.get(end, end)
            if end > start:
                out.append((name, start, end))
                previous_end = end
        return out

    def _ask_time(self, demo: Demonstration, torque: F, frame: int, before: str, after: str, window: int) -> int:
        first, last = max(0, frame - window), min(demo.num_frames - 1, frame + window)
        text = self.config.refine_prompt.format(before=before, after=after or "nothing", time=clock_text(frame / demo.fps, 2),
                                                signals=signal_lines(demo, range(first, last + 1), torque, decimals=2))

        def parse(reply: str) -> float:
            found = extract_json_object(reply)
            if found is None or "time_s" not in found:
                raise ValueError('the answer holds no JSON object with "time_s"')
            return parse_time(found["time_s"])

        seconds = self._ask(f"the time of the boundary at {clock_text(frame / demo.fps, 2)}", [{"type": "text", "text": text}],
                            REFINE_REPLY, parse, self.config.seed)
        return int(np.clip(round(seconds * demo.fps), first, last))

    # (d) entities

    def _name(self, demo: Demonstration, camera: CameraStream, objects: Mapping[str, str],
              actions: Sequence[GripperAction], runs: list[tuple[str, int, int]]) -> tuple[SkillSegment, ...]:
        if not runs:
            return ()
        margin = int(round(EVENT_MARGIN_S * demo.fps))
        segments: list[SkillSegment] = []
        for name, start, end in runs:
            previous = segments[-1] if segments and segments[-1].end == start else None
            held = previous.entities[0] if previous is not None and previous.name == "pick" else None
            held_text = (f"Before this skill the robot picked up: {held}.\n" if held is not None
                         else "Before this skill the robot held nothing, as far as the earlier skills tell.\n")
            text = self.config.entity_prompt.format(
                skill=name, start=clock_text(start / demo.fps), end=clock_text((end - 1) / demo.fps),
                objects=_object_lines(demo, objects, positions=True), held=held_text,
                events=_event_lines(demo, actions, start - margin, end + margin) or "(no closing or opening)",
            )
            step = max(1, (end - start) // self.config.entity_frames)
            frames = list(range(start, end, step))[: self.config.entity_frames]
            what = f"the objects of '{name}' {clock_text(start / demo.fps)}-{clock_text((end - 1) / demo.fps)}"
            entities, anchor = self._ask(what, [*self._images(camera, frames), {"type": "text", "text": text}], ENTITY_REPLY,
                                         lambda t, n=name: parse_entities(t, objects, n), self.config.seed)
            segments.append(SkillSegment(name, start, end, entities, anchor))
        return tuple(segments)


def _runs(labels: NDArray[np.int64]) -> list[tuple[int, int, int]]:
    """``(label, start, end)`` of each run of equal labels."""
    cuts = [0, *(np.flatnonzero(np.diff(labels)) + 1).tolist(), labels.size]
    return [(int(labels[a]), a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def _snap(frame: int, before: str, actions: Sequence[GripperAction], window: int) -> int:
    """The settled grasp (after a pick) or release (after a place; any after another skill)
    nearest ``frame`` within ``window`` frames; ``frame`` when there is none."""
    grasps = [a.grasp for a in actions]
    releases = [a.release for a in actions if a.release is not None]
    candidates = grasps if before == "pick" else releases if before == "place" else grasps + releases
    near = [c for c in candidates if abs(c - frame) <= window]
    return min(near, key=lambda c: (abs(c - frame), c)) if near else frame


def _object_lines(demo: Demonstration, objects: Mapping[str, str], positions: bool) -> str:
    """One line per given object: ``- name: description`` (and where it stood at the start)."""
    poses = initial_poses(demo.task.scene)
    lines = []
    for name in sorted(objects):
        line = f"- {name}: {objects[name]}"
        if positions and name in poses:
            x, y, z = poses[name][:3, 3]
            line += f"; at the start at ({x:.2f}, {y:.2f}, {z:.2f}) m"
        lines.append(line)
    return "\n".join(lines)


def _event_lines(demo: Demonstration, actions: Sequence[GripperAction], start: int, end: int) -> str:
    """The gripper's settled closings and openings within ``[start, end]``, with the TCP position."""
    events = []
    for action in actions:
        if start <= action.grasp <= end:
            what = "closed on something" if action.held else "closed on nothing"
            events.append((action.grasp, f"{what} ({action.width_m:.3f} m)"))
        if action.release is not None and start <= action.release <= end:
            events.append((action.release, "opened"))
    lines = []
    for frame, what in sorted(events):
        x, y, z = demo.ee_poses[frame, :3]
        lines.append(f"{clock_text(frame / demo.fps, 2)} the fingers {what}, the TCP at ({x:.2f}, {y:.2f}, {z:.2f}) m")
    return "\n".join(lines)
