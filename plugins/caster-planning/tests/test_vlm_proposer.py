"""``vlm`` SkeletonProposer against a real loopback HTTP server (caster_core.testing.chat_server):
the contract suite, the question, kept answers, the checking of answers, follow-ups, key frames
and clear errors."""

from __future__ import annotations

import base64
import json
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from caster_core.chat import ChatError, answers_in
from caster_core.errors import BadInputError, CasterError, ConfigError, MissingFileError
from caster_core.planning import PlanningProblem, SkillCall, format_skeleton
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.chat_server import FakeChatEndpoint
from caster_planning.enumerate import EnumerateProposer
from caster_planning.specs import VLM, VLMProposerConfig
from caster_planning.testing import fake_skeleton_answer, message_text
from caster_planning.vlm import FAILED_HEADER, VLMSkeletonProposer, key_frame_indices

SKILLS = ("pick[mug_a]", "pick[mug_b]", "place[mug_a,peg_1]", "place[mug_a,peg_2]", "place[mug_b,peg_1]",
          "place[mug_b,peg_2]", "open[door,cabinet]")
ENTITIES = {"mug_a": "a red mug", "mug_b": "a blue mug", "peg_1": "the left peg", "peg_2": "the right peg",
            "door": "the cabinet's door", "cabinet": "a wooden cabinet"}
GOAL = "hang(mug_a, peg_1) & hang(mug_b, ?)"


def problem(goal: str = GOAL) -> PlanningProblem:
    return PlanningProblem.of(goal, SKILLS, ENTITIES)


def proposer(base_url: str, **fields: Any) -> VLMSkeletonProposer:
    settings: dict[str, Any] = {"timeout_s": 5.0, "retries": 0, "retry_delay_s": 0.0, **fields}
    return VLMSkeletonProposer(VLMProposerConfig(base_url=base_url, model="m", **settings))


def skeleton(*keys: str) -> tuple[SkillCall, ...]:
    return tuple(SkillCall.parse(k) for k in keys)


def answering(*answers: list[Any]) -> Callable[[dict[str, Any]], str]:
    """A fake model that gives these ``skeletons`` lists in turn (the last one again after)."""
    given = list(answers)

    def answer(body: dict[str, Any]) -> str:
        return json.dumps({"skeletons": given.pop(0) if len(given) > 1 else given[0]})

    return answer


@parametrize_with_contracts(VLM)
def test_vlm_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def test_the_question_lists_skills_entities_goal_and_calls() -> None:
    with FakeChatEndpoint(fake_skeleton_answer) as endpoint:
        out = proposer(endpoint.base_url, skill_descriptions={"open": "swings the door open"}).propose(problem(), limit=4)
        [body] = endpoint.bodies
    assert out == EnumerateProposer().propose(problem(), (), 4)
    assert body["model"] == "m" and body["temperature"] == 0.0 and body["seed"] == 0 and body["stream"] is False
    [message] = body["messages"]
    text = message["content"]
    assert isinstance(text, str)  # no videos configured: plain text, no image parts
    for line in ("- open (e.g. open[door,cabinet]): swings the door open", "- pick (e.g. pick[mug_a]): grasps the object",
                 "- mug_a: a red mug", "- cabinet: a wooden cabinet", f"The goal: {GOAL}", "place[mug_b,peg_2]",
                 "Propose up to 4 skill skeletons"):
        assert line in text.splitlines() or any(row.startswith(line) for row in text.splitlines()), line
    assert '{"skeletons"' in text and FAILED_HEADER not in text


def test_answers_are_kept_and_reused(tmp_path: Path) -> None:
    with FakeChatEndpoint(fake_skeleton_answer) as endpoint:
        with answers_in(tmp_path / "answers"):
            first = proposer(endpoint.base_url).propose(problem(), limit=3)
            again = proposer(endpoint.base_url).propose(problem(), limit=3)
        assert endpoint.requests == 1 and first == again
        assert len(list((tmp_path / "answers").glob("*.json"))) == 1
        kept = proposer(endpoint.base_url, answers_dir=str(tmp_path / "own"))
        assert kept.propose(problem(), limit=3) == kept.propose(problem(), limit=3) == first
        assert endpoint.requests == 2  # answers_dir: once more, then from the folder


def test_unusable_skeletons_are_dropped_and_usable_ones_kept_in_order() -> None:
    failed = (skeleton("pick[mug_b]"),)
    answer = answering([
        ["pick[mug_a]", "wave[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]", "place[mug_b,peg_2]"],  # wave left out
        ["pick[mug_a]", "place[mug_a,peg_1]"],                                # mug_b never placed
        ["pick[mug_b]", "place[mug_b,peg_1]", "pick[mug_a]", "place[mug_a,peg_2]", "pick[mug_a]", "place[mug_a,peg_1]"],
        ["pick[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]", "place[mug_b,peg_2]"],  # repeat of the first
        "pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_1]",   # the string form
        ["pick[mug_a]", "place[mug_a,peg 2]"], 42, [],
    ])
    with FakeChatEndpoint(answer) as endpoint:
        out = proposer(endpoint.base_url, follow_ups=0).propose(problem(), failed, limit=8)
        [body] = endpoint.bodies
    assert [format_skeleton(s) for s in out] == [
        "pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_2]",
        "pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_1]",
    ]
    assert f"{FAILED_HEADER}\n- pick[mug_b]" in body["messages"][0]["content"]


def test_too_few_usable_skeletons_ask_again_with_what_was_wrong() -> None:
    answer = answering([["pick[mug_a]", "place[mug_a,peg_1]"], ["pick[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]", "place[mug_b,peg_1]"]],
                       [["open[door,cabinet]", "pick[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]", "place[mug_b,peg_2]"]])
    failed = (skeleton("pick[mug_b]"),)
    with FakeChatEndpoint(answer) as endpoint:
        out = proposer(endpoint.base_url, follow_ups=2).propose(problem(), failed, limit=2)
        first, second = endpoint.bodies  # two usable skeletons after the follow-up: no third request
    assert [format_skeleton(s) for s in out] == [
        "pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_1]",
        "open[door,cabinet] -> pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_2]",
    ]
    assert len(first["messages"]) == 1 and len(second["messages"]) == 3
    assert second["messages"][0] == first["messages"][0] and second["messages"][1]["role"] == "assistant"
    follow_up = message_text(second["messages"][2])
    assert "- pick[mug_a] -> place[mug_a,peg_1]: no call achieves hang(mug_b, ?)" in follow_up
    assert "Taken so far:\n- pick[mug_a] -> place[mug_a,peg_1] -> pick[mug_b] -> place[mug_b,peg_1]" in follow_up
    assert f"{FAILED_HEADER}\n- pick[mug_b]" in follow_up and "Propose up to 1 more" in follow_up


def test_failed_prefixes_are_respected_by_the_fake_model_and_by_the_check() -> None:
    failed = (skeleton("pick[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]"), skeleton("pick[mug_b]", "place[mug_b,peg_1]"))
    stubborn = answering([["pick[mug_b]", "place[mug_b,peg_1]", "pick[mug_a]", "place[mug_a,peg_1]"],
                          ["pick[mug_a]", "place[mug_a,peg_1]", "pick[mug_b]", "place[mug_b,peg_2]"],
                          ["pick[mug_b]", "place[mug_b,peg_2]", "pick[mug_a]", "place[mug_a,peg_1]"]])
    with FakeChatEndpoint(fake_skeleton_answer) as fake, FakeChatEndpoint(stubborn) as other:
        out = proposer(fake.base_url).propose(problem(), failed, limit=8)
        assert out == EnumerateProposer().propose(problem(), failed, 8) and len(out) >= 2
        assert not any(format_skeleton(s).startswith(format_skeleton(f)) for s in out for f in failed)
        assert proposer(other.base_url, follow_ups=0).propose(problem(), failed, limit=3) == (
            skeleton("pick[mug_b]", "place[mug_b,peg_2]", "pick[mug_a]", "place[mug_a,peg_1]"),)


def test_answers_without_a_usable_skeleton_are_a_clear_error() -> None:
    with FakeChatEndpoint(answering([["pick[mug_a]", "place[mug_a,peg_1]"]])) as endpoint:
        with pytest.raises(CasterError) as info:
            proposer(endpoint.base_url, follow_ups=1).propose(problem(), limit=2)
        assert endpoint.requests == 2
    assert "no usable skeleton" in info.value.message and "no call achieves hang(mug_b, ?)" in info.value.message
    assert "enumerate" in info.value.hint


def test_nothing_left_or_nothing_possible_gives_no_skeleton() -> None:
    with FakeChatEndpoint(answering([["pick[mug_a]", "place[mug_a,peg_1]"]])) as endpoint:
        every_pick = (skeleton("pick[mug_a]"), skeleton("pick[mug_b]"), skeleton("open[door,cabinet]"))
        assert proposer(endpoint.base_url).propose(problem(), every_pick, limit=2) == ()
        asked = endpoint.requests
        assert proposer(endpoint.base_url).propose(problem("hang(mug_a, cabinet)"), (), 2) == ()
        assert endpoint.requests == asked  # no call achieves the atom: not asked


def test_key_frames_of_skill_videos_go_as_jpeg_images(tmp_path: Path) -> None:
    video = tmp_path / "pick.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for t in range(10):
        writer.write(np.full((48, 64, 3), 20 * t, np.uint8))
    writer.release()
    frames = tmp_path / "demos" / "place"
    frames.mkdir(parents=True)
    for t in range(2):
        cv2.imwrite(str(frames / f"{t:03d}.png"), np.full((40, 40, 3), 200, np.uint8))
    with FakeChatEndpoint(fake_skeleton_answer) as endpoint:
        out = proposer(endpoint.base_url, skill_videos={"pick": str(video)}, skill_video_dir=str(tmp_path / "demos"),
                       key_frames=3, frame_size_px=32).propose(problem(), limit=2)
        [body] = endpoint.bodies
    assert out == EnumerateProposer().propose(problem(), (), 2)
    parts = body["messages"][0]["content"]
    kinds = [p["type"] for p in parts]
    assert kinds == ["text", "image_url", "image_url", "image_url", "text", "image_url", "image_url", "text"]  # open has none
    assert "skill pick" in parts[0]["text"] and "skill place" in parts[4]["text"] and "The goal:" in parts[-1]["text"]
    first_pick = parts[1]["image_url"]["url"]
    assert first_pick.startswith("data:image/jpeg;base64,")
    image = cv2.imdecode(np.frombuffer(base64.b64decode(first_pick.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (24, 32, 3)
    assert key_frame_indices(10, 3) == [0, 4, 9] and key_frame_indices(2, 3) == [0, 1] and key_frame_indices(5, 1) == [0]


def test_a_missing_skill_video_is_a_clear_error(tmp_path: Path) -> None:
    with FakeChatEndpoint(fake_skeleton_answer) as endpoint:
        with pytest.raises(MissingFileError, match="pick.mp4"):
            proposer(endpoint.base_url, skill_videos={"pick": str(tmp_path / "pick.mp4")}).propose(problem(), limit=1)
        assert endpoint.requests == 0


@pytest.mark.parametrize("fields, fragment", [({}, "no base_url and no model"), ({"base_url": "http://127.0.0.1:1/v1"}, "no model"),
                                              ({"model": "m"}, "no base_url")])
def test_no_endpoint_or_model_is_a_clear_error(fields: dict[str, Any], fragment: str) -> None:
    with pytest.raises(BadInputError) as info:
        VLM.create(fields)
    assert fragment in info.value.message and "base_url" in info.value.hint


@pytest.mark.parametrize("fields, fragment", [
    ({"base_url": "127.0.0.1:8000/v1"}, "http:// or https://"),
    ({"prompt_template": "{goal} {calls} {robot}"}, "unknown fields ['robot']"),
    ({"prompt_template": "{goal}"}, "{calls}"),
])
def test_bad_config_names_the_field(fields: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        VLM.validate_config({"base_url": "http://127.0.0.1:1/v1", "model": "m", **fields})


def test_no_server_or_no_json_is_a_chat_error_with_a_hint() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ChatError) as info:
        proposer(f"http://127.0.0.1:{port}/v1").propose(problem(), limit=1)
    assert "skeleton_proposer 'vlm': no usable reply" in info.value.message and "running" in info.value.hint
    with FakeChatEndpoint(lambda body: "pick the red mug first") as endpoint:
        with pytest.raises(ChatError) as info:
            proposer(endpoint.base_url, retries=1).propose(problem(), limit=1)
        assert endpoint.requests == 2
    assert "no JSON object" in info.value.message and "max_tokens" in info.value.hint
