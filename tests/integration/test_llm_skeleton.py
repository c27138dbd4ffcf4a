"""The LLM path through the real ``ollama`` client against a server speaking Ollama's API."""

import json
import socket

import pytest

from app.soak.ollama_stub import OllamaStub
from services.llm import OllamaClient
from services.planning.llm_skeleton import build_prompt, llm_skeleton, schema
from services.scenarios import load_mission

GOOD_ASV = json.dumps(
    {
        "steps": [
            {"macro": "turn_left", "duration": 2},
            {"macro": "move_forward", "duration": 20},
            {"macro": "turn_right", "duration": 2},
            {"macro": "move_forward", "duration": 15},
        ]
    }
)


def test_one_call_returns_a_validated_skeleton() -> None:
    m = load_mission("asv", "avoid_tower")
    with OllamaStub() as srv:
        srv.answers = [GOOD_ASV]
        client = OllamaClient(host=srv.url, timeout_s=5)
        out = llm_skeleton(m, client)
    assert out.status == "ok" and out.skeleton.macros[0] == "turn_left"
    assert client.calls == 1 and len(srv.requests) == 1
    body = srv.requests[0]["body"]
    assert body["model"] == "gemma4:26b" and body["options"]["temperature"] == 0.3
    assert body["stream"] is False and body["format"] == schema("asv")
    assert "cannot move sideways" in body["messages"][0]["content"]
    assert out.detail["raw"] == GOOD_ASV and len(out.detail["prompt_hash"]) == 64


@pytest.mark.parametrize(
    ("answer", "reason"),
    [
        ("not json {", "answer is not JSON"),
        (
            json.dumps({"steps": [{"macro": "sway_left", "duration": 3}]}),
            "sway, which the ASV cannot",
        ),
        (json.dumps({"steps": [{"macro": "barrel", "duration": 3}]}), "unknown macro 'barrel"),
        (json.dumps({"steps": [{"macro": "move_forward", "duration": -1}]}), "duration -1 outside"),
        (json.dumps({"steps": [{"macro": "move_forward", "duration": 1e6}]}), "outside (0, 120"),
        (json.dumps({"plan": []}), "no non-empty 'steps'"),
    ],
)
def test_bad_answers_are_rejected_with_a_reason(answer: str, reason: str) -> None:
    with OllamaStub() as srv:
        srv.answers = [answer]
        out = llm_skeleton(load_mission("asv", "slalom"), OllamaClient(host=srv.url, timeout_s=5))
    assert out.status == "rejected" and out.skeleton is None
    assert reason in out.detail["reason"] and out.detail["raw"] == answer


def test_model_not_found_is_unavailable_with_the_fix() -> None:
    with OllamaStub() as srv:
        srv.answers = [("status", 404, "model 'gemma4:26b' not found")]
        out = llm_skeleton(load_mission("auv", "slalom"), OllamaClient(host=srv.url, timeout_s=5))
    assert out.status == "unavailable"
    assert "HTTP 404" in out.detail["reason"] and "ollama pull gemma4:26b" in out.detail["reason"]


def test_timeout_is_unavailable() -> None:
    with OllamaStub() as srv:
        srv.answers = [("sleep", 2.0)]
        out = llm_skeleton(load_mission("auv", "slalom"), OllamaClient(host=srv.url, timeout_s=0.5))
    assert out.status == "unavailable" and "timed out" in out.detail["reason"]


def test_unreachable_server_is_unavailable() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = llm_skeleton(load_mission("asv", "slalom"), OllamaClient(host=f"http://127.0.0.1:{port}"))
    assert out.status == "unavailable" and "unreachable" in out.detail["reason"]


def test_auv_prompt_lists_nine_macros_and_boxes() -> None:
    system, user = build_prompt(load_mission("auv", "avoid_turbine"))
    assert system.count("\n- ") == 9 and "sway_left" in system
    assert "monopile M1" in user and "depth is +z" in system
