"""The ``vlm`` SkeletonProposer: a (vision-)language model ranks skill skeletons for a goal.

One conversation per ``propose`` over an OpenAI-compatible endpoint
(:class:`caster_core.chat.ChatClient`), as in the STACK supplement's skeleton prompt. The
question lists the learned skills (name, what it does in words, an example call), and, when
demonstrations are configured, ``key_frames`` JPEG frames of each skill's demonstration video
as image parts before the text; the scene's entities with their descriptions; the goal; the
skill calls the library offers in this scene, one per line; how many skeletons to give; the
failed prefixes, when there are any; and the reply format
``{"skeletons": [["pick[mug]", "place[mug,peg]"], ...]}``, best first.

Every skeleton of the answer is checked against the problem, in the model's order: calls the
library does not offer are left out; a skeleton is dropped when it then lacks a call that
achieves some goal atom (:func:`caster_core.planning.achieves`), begins with a failed prefix,
or repeats one already taken. While fewer than ``limit`` remain, the model is asked again in
the same conversation, ``follow_ups`` times at most, with the skeletons taken, those rejected
and why, and the failed prefixes. Requests are sent with ``temperature`` and ``seed``, and the
answers are kept and reused inside :func:`caster_core.chat.answers_in` (``answers_dir`` or the
pipeline run's folder), so the same problem and prefixes give the same skeletons.

A goal some atom of which no call achieves gives ``()`` without asking. Answers that leave no
usable skeleton while one exists (as :class:`~caster_planning.enumerate.EnumerateProposer`
finds) are an error; once the failed prefixes cover every skeleton, ``()``.
"""

from __future__ import annotations

import base64
import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.chat import ChatClient, answers_in, extract_json_object, reply_content
from caster_core.errors import BadInputError, CasterError
from caster_core.planning import PlanningProblem, Skeleton, SkillCall, achieves, format_skeleton, goal_chains, starts_with
from caster_planning.specs import DEFAULT_SKILL_DESCRIPTIONS, EnumerateConfig, VLMProposerConfig

__all__ = ["FAILED_HEADER", "REPLY_FORMAT", "Checked", "VLMSkeletonProposer", "check_skeletons", "entity_lines",
           "key_frame_indices", "parse_skeletons", "skill_lines"]

WHO = "skeleton_proposer 'vlm'"
REPLY_FORMAT = (
    "Answer with only a JSON object of this form and nothing else: "
    '{"skeletons": [["<skill call>", "<skill call>", ...], ...]} '
    '(best first; each skeleton the list of its calls in order, e.g. ["pick[mug]", "place[mug,peg]"]).'
)
FAILED_HEADER = "These skeleton prefixes could not be carried out by the robot; no skeleton may begin with one of them:"
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm")


# --- the question ------------------------------------------------------------------------------------


def skill_lines(problem: PlanningProblem, descriptions: dict[str, str]) -> str:
    """One line per skill name of the library: ``- pick (e.g. pick[mug_a]): what it does``."""
    lines = []
    for name in sorted({c.name for c in problem.skills}):
        example = next(c for c in problem.skills if c.name == name)
        lines.append(f"- {name} (e.g. {example.key}): {descriptions.get(name, 'a learned skill')}")
    return "\n".join(lines) or "(none)"


def entity_lines(problem: PlanningProblem) -> str:
    """One line per entity, ``- mug_a: a red mug``: the problem's entities in their order, then
    any other entity a call names (without a description)."""
    named = dict(problem.entities)
    for call in problem.skills:
        for entity in call.entities:
            named.setdefault(entity, "")
    return "\n".join(f"- {name}: {text}" if text else f"- {name}" for name, text in named.items()) or "(none)"


def _failed_block(failed: Sequence[Skeleton]) -> str:
    return FAILED_HEADER + "\n" + "\n".join(f"- {format_skeleton(p)}" for p in failed) if failed else ""


# --- the answer --------------------------------------------------------------------------------------


def parse_skeletons(text: str) -> list[Any]:
    """The raw items of the reply's ``skeletons`` list; ``ValueError`` when the reply holds no
    JSON object with such a list (the request is then tried again)."""
    found = extract_json_object(text)
    if found is None:
        raise ValueError(f"the reply holds no JSON object: {text[:120]!r}")
    items = found.get("skeletons")
    if not isinstance(items, list):
        raise ValueError(f'the JSON object has no list "skeletons": {str(found)[:120]!r}')
    return items


@dataclass(frozen=True)
class Checked:
    """What :func:`check_skeletons` made of an answer: the usable skeletons (new ones, in the
    model's order), the rejected ones with why, and the calls left out because the library does
    not offer them."""

    usable: tuple[Skeleton, ...]
    rejected: tuple[tuple[str, str], ...]
    left_out: tuple[str, ...]


def _calls_of(item: Any) -> list[str] | None:
    if isinstance(item, str):
        return [part.strip() for part in item.split("->") if part.strip()]
    if isinstance(item, list) and all(isinstance(k, str) for k in item):
        return [k.strip() for k in item]
    return None


def check_skeletons(items: Sequence[Any], problem: PlanningProblem, failed: Sequence[Skeleton] = (),
                    taken: Sequence[Skeleton] = ()) -> Checked:
    """Check an answer's skeletons against ``problem`` (module docstring); ``taken`` are those
    already accepted (a repeat is rejected)."""
    offered = set(problem.skills)
    seen = set(taken)
    usable: list[Skeleton] = []
    rejected: list[tuple[str, str]] = []
    left_out: list[str] = []
    for item in items:
        keys = _calls_of(item)
        if keys is None:
            rejected.append((str(item)[:80], "not a list of skill calls"))
            continue
        calls = []
        for key in keys:
            try:
                call = SkillCall.parse(key)
            except BadInputError:
                call = None
            if call in offered:
                calls.append(call)
            elif key not in left_out:
                left_out.append(key)
        skeleton: Skeleton = tuple(calls)
        written = " -> ".join(keys) or "(empty)"
        missing = [str(atom) for atom in problem.atoms if not any(achieves(c, atom) for c in skeleton)]
        prefix = next((p for p in failed if starts_with(skeleton, p)), None)
        if missing:
            rejected.append((written, f"no call achieves {', '.join(missing)}"))
        elif prefix is not None:
            rejected.append((written, f"begins with the failed prefix {format_skeleton(prefix)}"))
        elif skeleton in seen:
            rejected.append((written, "repeats a skeleton already taken"))
        else:
            seen.add(skeleton)
            usable.append(skeleton)
    return Checked(tuple(usable), tuple(rejected), tuple(left_out))


def _follow_up(checked: Checked, taken: Sequence[Skeleton], failed: Sequence[Skeleton], wanted: int) -> str:
    parts = [f"That answer gives {len(checked.usable)} new usable skeleton(s)."]
    if taken:
        parts.append("Taken so far:\n" + "\n".join(f"- {format_skeleton(s)}" for s in taken))
    if checked.rejected:
        parts.append("Not usable:\n" + "\n".join(f"- {written}: {why}" for written, why in checked.rejected))
    if checked.left_out:
        parts.append("These calls are not in the list of skill calls and were left out: " + ", ".join(checked.left_out))
    if failed:
        parts.append(_failed_block(failed))
    parts.append(f"Propose up to {wanted} more skill skeletons that reach the whole goal, different from those taken, "
                 "each call copied exactly from the list of skill calls. " + REPLY_FORMAT)
    return "\n\n".join(parts)


# --- key frames ----------------------------------------------------------------------------------------


def key_frame_indices(num_frames: int, count: int) -> list[int]:
    """``count`` frame indices spread evenly over ``num_frames``, first and last included (all when fewer)."""
    if num_frames <= count:
        return list(range(num_frames))
    if count == 1:
        return [0]
    return [int(i) for i in np.round(np.linspace(0, num_frames - 1, count)).astype(int)]


def _jpeg_url(frame: NDArray[np.uint8], longest_side_px: int, quality: int) -> str:
    import cv2

    height, width = frame.shape[:2]
    scale = longest_side_px / max(height, width)
    if scale < 1.0:
        frame = cv2.resize(frame, (max(1, round(width * scale)), max(1, round(height * scale))), interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise BadInputError(f"{WHO}: could not JPEG-encode a frame of shape {frame.shape}", "check the skill's demonstration video")
    return "data:image/jpeg;base64," + base64.b64encode(data.tobytes()).decode("ascii")


# --- the proposer ----------------------------------------------------------------------------------------


class VLMSkeletonProposer:
    """Skeletons from a model's ranked answer, checked against the problem (module docstring)."""

    def __init__(self, config: VLMProposerConfig | None = None) -> None:
        config = config or VLMProposerConfig()
        missing = [name for name in ("base_url", "model") if getattr(config, name) is None]
        if missing:
            raise BadInputError(
                f"{WHO}: no {' and no '.join(missing)} configured; the proposer asks a model and connects nowhere without one",
                "set base_url (e.g. http://127.0.0.1:8000/v1) and model (--proposer-set base_url=... --proposer-set model=...), "
                "or use the proposer enumerate")
        assert config.base_url is not None
        self.config = config
        self.descriptions = {**DEFAULT_SKILL_DESCRIPTIONS, **config.skill_descriptions}
        self._client = ChatClient(
            WHO, config.base_url, api_key_env=config.api_key_env, timeout_s=config.timeout_s, retries=config.retries,
            retry_delay_s=config.retry_delay_s,
            malformed_hint=(f"the model at {config.base_url} did not answer with the JSON skeletons: raise max_tokens, "
                            "set json_response_format: true if the server supports it, or adjust prompt_template"),
        )
        self._frames: dict[str, tuple[str, ...]] = {}

    def question(self, problem: PlanningProblem, failed: Sequence[Skeleton], limit: int) -> str:
        """The text of the first user message."""
        text = self.config.prompt_template.format(
            skills=skill_lines(problem, self.descriptions), entities=entity_lines(problem),
            goal=" & ".join(str(a) for a in problem.atoms), calls="\n".join(c.key for c in problem.skills), limit=limit)
        return "\n\n".join(part for part in (text, _failed_block(failed), REPLY_FORMAT) if part)

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        """Up to ``limit`` checked skeletons, the model's best first, none starting with any of
        ``failed_prefixes``."""
        if limit < 1:
            raise BadInputError(f"{WHO}: limit must be at least 1, got {limit}", "ask for one skeleton or more")
        failed = tuple(tuple(p) for p in failed_prefixes)
        chains, _ = goal_chains(problem)
        if any(not options for options in chains):  # some atom no call achieves: nothing to ask
            return ()
        taken: list[Skeleton] = []
        last: Checked | None = None
        with self._answers():
            messages: list[dict[str, Any]] = [{"role": "user", "content": self._content(problem, failed, limit)}]
            for round_ in range(self.config.follow_ups + 1):
                text, items = self._client.ask(self._body(messages), _read)
                last = check_skeletons(items, problem, failed, taken)
                taken += last.usable
                if len(taken) >= limit or round_ == self.config.follow_ups:
                    break
                messages += [{"role": "assistant", "content": text},
                             {"role": "user", "content": _follow_up(last, taken, failed, limit - len(taken))}]
        if not taken and self._solvable(problem, failed):
            why = "; ".join(f"{written}: {reason}" for written, reason in (last.rejected if last else ())[:3]) or "it gave none"
            raise CasterError(
                f"{WHO}: the model's answers hold no usable skeleton for {problem.goal!r} after {self.config.follow_ups + 1} "
                f"answer(s) ({why})",
                "try another model, raise follow_ups or max_tokens, describe the skills (skill_descriptions), or use the proposer enumerate")
        return tuple(taken[:limit])

    def _solvable(self, problem: PlanningProblem, failed: tuple[Skeleton, ...]) -> bool:
        from caster_planning.enumerate import EnumerateProposer

        return bool(EnumerateProposer(EnumerateConfig()).propose(problem, failed, 1))

    def _content(self, problem: PlanningProblem, failed: tuple[Skeleton, ...], limit: int) -> str | list[dict[str, Any]]:
        text = self.question(problem, failed, limit)
        parts: list[dict[str, Any]] = []
        for name in sorted({c.name for c in problem.skills}):
            urls = self._key_frames(name)
            if urls:
                parts.append({"type": "text", "text": f"Key frames, in time order, of a demonstration of the skill {name}:"})
                parts += [{"type": "image_url", "image_url": {"url": url}} for url in urls]
        return [*parts, {"type": "text", "text": text}] if parts else text

    def _video_path(self, name: str) -> Path | None:
        config = self.config
        if config.skill_videos and name in config.skill_videos:
            return Path(config.skill_videos[name])
        if config.skill_video_dir is not None:
            folder = Path(config.skill_video_dir)
            for candidate in [folder / f"{name}{suffix}" for suffix in VIDEO_SUFFIXES] + [folder / name]:
                if candidate.exists():
                    return candidate
        return None

    def _key_frames(self, name: str) -> tuple[str, ...]:
        """The key frames of skill ``name``'s demonstration as JPEG data URLs (none without one); read once."""
        if name not in self._frames:
            from caster_core.videofile import read_frame_folder, read_video

            path = self._video_path(name)
            if path is None:
                self._frames[name] = ()
            else:
                frames = read_frame_folder(path) if path.is_dir() else read_video(path)[0]
                self._frames[name] = tuple(_jpeg_url(frames[i], self.config.frame_size_px, self.config.jpeg_quality)
                                           for i in key_frame_indices(len(frames), self.config.key_frames))
        return self._frames[name]

    @contextlib.contextmanager
    def _answers(self) -> Iterator[None]:
        if self.config.answers_dir is None:
            yield
            return
        with answers_in(Path(self.config.answers_dir)):
            yield

    def _body(self, messages: list[dict[str, Any]]) -> dict[str, Any]:
        config = self.config
        body: dict[str, Any] = {"model": config.model, "messages": messages, "temperature": config.temperature,
                                "seed": config.seed, "max_tokens": config.max_tokens, "stream": False}
        if config.json_response_format:
            body["response_format"] = {"type": "json_object"}
        return body


def _read(payload: Any) -> tuple[str, list[Any]]:
    text, finish_reason = reply_content(payload)
    try:
        return text, parse_skeletons(text)
    except ValueError as exc:
        cut = " (cut off at max_tokens)" if finish_reason == "length" else ""
        raise ValueError(f"{exc}{cut}") from None
