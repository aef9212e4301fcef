"""The ``vlm`` TemporalSegmenter against a real loopback HTTP server (caster_core.testing.chat_server)."""

from __future__ import annotations

import base64
import json
import re
import socket
from pathlib import Path
from typing import Any

import pytest

from caster_core.chat import ChatError
from caster_core.errors import BadInputError, CasterError, ConfigError
from caster_core.testing.chat_server import FakeChatEndpoint, request_text
from caster_core.testing.demo_fixtures import tiny_demonstration
from caster_temporal.specs import VLM
from caster_temporal.testing import fake_vlm_answer
from caster_temporal.vlm import (
    PROPOSAL_REPLY,
    Proposal,
    VLMTemporalSegmenter,
    clock_text,
    parse_entities,
    parse_skills,
    parse_time,
)

SIGNAL_LINE = re.compile(r"^\d\d:\d\d gripper=\d\.\d{3} m torque=-?\d+\.\d\d N m$")


def segmenter(base_url: str, **fields: Any) -> VLMTemporalSegmenter:
    return VLM.create({"base_url": base_url, "model": "m", "timeout_s": 5.0, "retries": 0, "retry_delay_s": 0.0, **fields})


def keys(segments: Any) -> list[str]:
    return [s.key for s in segments]


def test_a_proposal_shows_jpeg_frames_and_signal_lines_at_one_per_second() -> None:
    demo, truth = tiny_demonstration("pick_place")
    with FakeChatEndpoint(fake_vlm_answer) as endpoint:
        segments = segmenter(endpoint.base_url).segment(demo, demo.task.object_descriptions())
        proposal, *entity_questions = endpoint.bodies
    assert keys(segments) == keys(truth.segments)
    content = proposal["messages"][0]["content"]
    images = [part for part in content if part["type"] == "image_url"]
    duration_s = (demo.num_frames - 1) / demo.fps
    assert len(images) == int(duration_s) + 1
    for image in images:
        url = image["image_url"]["url"]
        assert url.startswith("data:image/jpeg;base64,")
        assert base64.b64decode(url.split(",", 1)[1])[:2] == b"\xff\xd8"
    text = request_text(proposal)
    lines = [line for line in text.splitlines() if "gripper=" in line and line[:2].isdigit()]
    assert len(lines) == len(images) and all(SIGNAL_LINE.match(line) for line in lines)
    assert lines[0].startswith("00:00 gripper=0.080 m") and '"skills"' in text and demo.goal in text
    assert proposal["temperature"] == 0.0 and proposal["seed"] == 0 and proposal["model"] == "m"
    # One entity question per segment, naming the objects with their start positions.
    assert len(entity_questions) == len(segments)
    place = request_text(entity_questions[1])
    assert "picked up: block." in place and "- bowl: a blue bowl; at the start at (0.50, 0.15, 0.02) m" in place


def test_boundaries_are_refined_on_the_signals_or_by_the_model() -> None:
    demo, truth = tiny_demonstration("two_picks")
    objects = demo.task.object_descriptions()
    with FakeChatEndpoint(fake_vlm_answer) as endpoint:
        coarse = segmenter(endpoint.base_url, refine="none").segment(demo, objects)
        by_signals = segmenter(endpoint.base_url).segment(demo, objects)
        before = endpoint.requests
        by_model = segmenter(endpoint.base_url, refine="model").segment(demo, objects)
        refinements = [b for b in endpoint.bodies[before:] if '"time_s"' in request_text(b)]
    assert keys(coarse) == keys(by_signals) == keys(by_model) == keys(truth.segments)
    assert len(refinements) == len(truth.segments) - 1  # every boundary but the clock's end

    def error(segments: Any) -> float:
        return max(abs(a.end - b.end) for a, b in zip(segments, truth.segments, strict=True)) / demo.fps

    assert error(by_signals) <= 0.15 and error(by_model) <= 0.15 and error(coarse) <= 1.0
    assert error(by_signals) < error(coarse)
    text = request_text(refinements[0])
    assert re.search(r"^\d\d:\d\d\.\d\d gripper=\d\.\d{3} m", text, re.M)


def test_overlapping_windows_and_several_samples_are_aggregated() -> None:
    demo, truth = tiny_demonstration("two_picks")
    with FakeChatEndpoint(fake_vlm_answer) as endpoint:
        plugin = segmenter(endpoint.base_url, window_s=6.0, window_overlap_s=2.0, num_samples=2)
        segments = plugin.segment(demo, demo.task.object_descriptions())
        proposals = [b for b in endpoint.bodies if '"skills"' in request_text(b)]
    windows = plugin.windows(demo)
    assert len(windows) >= 3 and windows[0][0] == 0 and windows[-1][1] == demo.num_frames
    assert len(proposals) == 2 * len(windows)
    assert sorted({p["seed"] for p in proposals}) == [0, 1]
    assert keys(segments) == keys(truth.segments)
    for got, true in zip(segments, truth.segments, strict=True):
        assert abs(got.end - true.end) / demo.fps <= 0.15


def test_aggregation_weights_votes_by_how_central_a_frame_is() -> None:
    demo, _ = tiny_demonstration("pick_place")
    plugin = segmenter("http://127.0.0.1:9/v1", cover_clock=False, min_segment_s=0.0)
    T = demo.num_frames
    # Two windows disagree on frames 50-100: the one whose centre is nearer wins each frame.
    first = Proposal(0, 100, (("pick", 0, 100),))
    second = Proposal(50, 150, (("place", 50, 150),))
    assert plugin.aggregate(demo, [first, second]) == [("pick", 0, 75), ("place", 75, 150)]
    # A lone dissenting vote is outvoted; with cover_clock the runs cover the clock.
    dissent = Proposal(0, 100, (("place", 0, 80),))
    assert segmenter("http://127.0.0.1:9/v1").aggregate(demo, [first, first, dissent]) == [("pick", 0, T)]


def test_a_second_run_is_answered_from_the_answers_folder(tmp_path: Path) -> None:
    demo, _ = tiny_demonstration("pick_place")
    objects = demo.task.object_descriptions()
    with FakeChatEndpoint(fake_vlm_answer) as endpoint:
        first = segmenter(endpoint.base_url, answers_dir=str(tmp_path)).segment(demo, objects)
        asked = endpoint.requests
        again = segmenter(endpoint.base_url, answers_dir=str(tmp_path)).segment(demo, objects)
        assert endpoint.requests == asked > 0
    assert again == first
    assert len(list(tmp_path.glob("*.json"))) == asked
    kept = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert kept["model"] == "m" and "response" in kept


def test_an_invalid_answer_is_given_back_with_what_is_wrong() -> None:
    demo, truth = tiny_demonstration("pick_place")
    answers: list[str] = []

    def answer(body: dict[str, Any]) -> str:
        if '"skills"' in request_text(body) and not answers:
            answers.append("bad")
            return '{"skills": [{"name": "grab", "start_s": 0, "end_s": 2}]}'
        if len(body["messages"]) > 1:  # the correction: answer the first question
            return fake_vlm_answer({"messages": body["messages"][:1]})
        return fake_vlm_answer(body)

    with FakeChatEndpoint(answer) as endpoint:
        segments = segmenter(endpoint.base_url).segment(demo, demo.task.object_descriptions())
        first, second = endpoint.bodies[:2]
    assert keys(segments) == keys(truth.segments)
    assert len(first["messages"]) == 1 and len(second["messages"]) == 3
    assert "skills[0].name 'grab' is not one of ['pick', 'place']" in second["messages"][2]["content"]


def test_a_malformed_answer_is_a_clear_error() -> None:
    demo, _ = tiny_demonstration("pick_place")
    with FakeChatEndpoint(lambda body: "I can see a robot arm moving a red block.") as endpoint:
        with pytest.raises(CasterError) as info:
            segmenter(endpoint.base_url, corrections=1).segment(demo, demo.task.object_descriptions())
        assert endpoint.requests == 2
    message = info.value.message
    assert message.startswith("temporal_segmenter 'vlm': no usable answer on the skills of 00:00-00:07 after 2 tries")
    assert "no JSON object" in message and info.value.hint and "\n" not in message


def test_a_bad_entity_answer_is_a_clear_error() -> None:
    demo, _ = tiny_demonstration("pick_place")

    def answer(body: dict[str, Any]) -> str:
        if '"entities"' in request_text(body):
            return '{"entities": ["giraffe"], "anchor": "giraffe"}'
        return fake_vlm_answer(body)

    with FakeChatEndpoint(answer) as endpoint:
        with pytest.raises(CasterError, match=r"on the objects of 'pick' 00:00-00:02 after 1 tries: entities \['giraffe'\]"):
            segmenter(endpoint.base_url, corrections=0).segment(demo, demo.task.object_descriptions())


def test_an_unreachable_endpoint_is_a_one_line_error_with_a_hint() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    demo, _ = tiny_demonstration("pick_place")
    with pytest.raises(ChatError) as info:
        segmenter(f"http://127.0.0.1:{port}/v1").segment(demo, demo.task.object_descriptions())
    assert info.value.message.startswith("temporal_segmenter 'vlm': no usable reply from")
    assert "\n" not in info.value.message and "running" in info.value.hint


def test_a_missing_api_key_and_bad_windows_are_clear_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CASTER_TEST_NO_SUCH_KEY", raising=False)
    with pytest.raises(BadInputError, match="CASTER_TEST_NO_SUCH_KEY"):
        segmenter("http://127.0.0.1:9/v1", api_key_env="CASTER_TEST_NO_SUCH_KEY")
    with pytest.raises(ConfigError, match="window_overlap_s"):
        VLM.validate_config({"base_url": "http://x/v1", "model": "m", "window_s": 5, "window_overlap_s": 5})
    with pytest.raises(ConfigError, match=r"proposal_prompt: .*unknown fields \['task'\]"):
        VLM.validate_config({"base_url": "http://x/v1", "model": "m", "proposal_prompt": "Do {task}"})
    with pytest.raises(ConfigError, match="base_url"):
        VLM.validate_config({"base_url": "localhost:8000", "model": "m"})
    demo, _ = tiny_demonstration("pick_place")
    with pytest.raises(BadInputError, match="no camera 'top'"):
        segmenter("http://127.0.0.1:9/v1", camera="top").segment(demo, demo.task.object_descriptions())


def test_parsers_say_what_is_wrong() -> None:
    assert parse_time(3) == 3.0 and parse_time("01:02.5") == 62.5 and parse_time("7") == 7.0
    for bad in ("soon", -1, True, None, "1:2:3:4"):
        with pytest.raises(ValueError):
            parse_time(bad)
    assert parse_skills('```json\n{"skills": [{"name": "pick", "start_s": "00:01", "end_s": 9}]}\n```', ("pick",), 4.0) == [
        ("pick", 1.0, 4.0)]
    assert parse_skills('{"skills": []}', ("pick",), 4.0) == []
    with pytest.raises(ValueError, match="ends"):
        parse_skills('{"skills": [{"name": "pick", "start_s": 3, "end_s": 2}]}', ("pick",), 4.0)
    objects = {"block": "", "bowl": ""}
    assert parse_entities('{"entities": ["bowl", "block"], "anchor": "bowl"}', objects, "place") == (("block", "bowl"), "bowl")
    assert parse_entities('{"entities": ["block"]}', objects, "pick") == (("block",), "block")
    with pytest.raises(ValueError, match="give both"):
        parse_entities('{"entities": ["block"], "anchor": "block"}', objects, "place")
    with pytest.raises(ValueError, match="anchor 'mug'"):
        parse_entities('{"entities": ["block", "bowl"], "anchor": "mug"}', objects, "place")
    assert clock_text(0) == "00:00" and clock_text(59.7) == "01:00" and clock_text(62.346, 2) == "01:02.35"


def test_the_prompts_are_the_config_s() -> None:
    demo, _ = tiny_demonstration("pick_place")
    with FakeChatEndpoint(fake_vlm_answer) as endpoint:
        segmenter(endpoint.base_url, proposal_prompt="Frames {start}-{end} of: {goal}.\n{signals}",
                  entity_frames=2).segment(demo, demo.task.object_descriptions())
        proposal, entity = endpoint.bodies[:2]
    assert request_text(proposal).startswith("Frames 00:00-00:07 of: put(block, bowl).\n00:00 gripper=0.080 m")
    assert request_text(proposal).endswith(PROPOSAL_REPLY)
    assert sum(part["type"] == "image_url" for part in entity["messages"][0]["content"]) == 2
