"""The OpenAI-compatible backend through the real ``openai`` client against a server speaking
that protocol, and how ``WMPLAN_LLM_BACKEND`` picks a backend."""

from __future__ import annotations

import json
import socket

import pytest

from app.soak.ollama_stub import OllamaStub
from services.llm.openai_compat import OpenAIClient
from services.llm.select import LLMConfig, LLMSelector
from services.planning.llm_skeleton import llm_skeleton, schema
from services.scenarios import load_mission
from tests.openai_stub import OpenAIStub

GOOD = json.dumps(
    {"steps": [{"macro": "turn_left", "duration": 2}, {"macro": "move_forward", "duration": 20}]}
)


def _dead_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_one_call_with_the_schema_as_response_format() -> None:
    with OpenAIStub() as srv:
        srv.answers = [GOOD]
        client = OpenAIClient(srv.url, "smollm2-135m", api_key="k-1", timeout_s=5)
        out = llm_skeleton(load_mission("asv", "avoid_tower"), client)
    assert out.status == "ok" and out.skeleton.macros == ["turn_left", "move_forward"]
    assert out.detail["backend"] == "openai" and out.detail["model"] == "smollm2-135m"
    (req,) = srv.requests
    body = req["body"]
    assert req["path"] == "/v1/chat/completions" and req["headers"]["Authorization"] == "Bearer k-1"
    assert body["response_format"]["type"] == "json_schema"
    assert body["response_format"]["json_schema"]["schema"] == schema("asv")
    assert body["temperature"] == 0.3 and body["messages"][0]["role"] == "system"
    assert "cannot move sideways" in body["messages"][0]["content"]


@pytest.mark.parametrize(
    ("behaviour", "status", "reason"),
    [
        (("status", 404, "model 'x' not found"), "unavailable", "HTTP 404"),
        (("status", 503, "loading"), "unavailable", "HTTP 503"),
        (("sleep", 2.0), "unavailable", "timed out after 0.5 s"),
        ("", "unavailable", "no content"),
        ("the boat should go left", "rejected", "answer is not JSON"),
        (json.dumps({"steps": [{"macro": "sway_left", "duration": 3}]}), "rejected", "sway"),
    ],
)
def test_failures_are_named(behaviour, status: str, reason: str) -> None:
    with OpenAIStub() as srv:
        srv.answers = [behaviour]
        out = llm_skeleton(load_mission("asv", "slalom"), OpenAIClient(srv.url, "m", timeout_s=0.5))
    assert out.status == status and reason in out.detail["reason"], out.detail


def test_unreachable_server_is_unavailable() -> None:
    client = OpenAIClient(f"http://127.0.0.1:{_dead_port()}/v1", "m", timeout_s=2)
    out = llm_skeleton(load_mission("asv", "slalom"), client)
    assert out.status == "unavailable" and "unreachable" in out.detail["reason"]


def test_the_backend_setting_picks_the_client_and_readyz_names_it(tmp_path) -> None:
    with OpenAIStub() as srv:
        sel = LLMSelector(LLMConfig("openai", model="smollm2-135m", openai_base_url=srv.url))
        assert sel.client(5).backend == "openai"
        assert sel.status() == {
            "backend": "openai",
            "model": "smollm2-135m",
            "base_url": srv.url,
            "status": "ok",
        }
    with OllamaStub() as srv:  # auto: Ollama where it answers
        sel = LLMSelector(LLMConfig("auto", ollama_host=srv.url))
        assert sel.resolve() == "ollama" and sel.client(5).backend == "ollama"
        assert sel.status()["status"] == "ok" and sel.status()["model"] == "gemma4:26b"
    dead = f"http://127.0.0.1:{_dead_port()}"
    # auto with no Ollama: the local model, or Ollama (unavailable) where none is installed
    missing = LLMSelector(LLMConfig("auto", ollama_host=dead, local_model_path=tmp_path / "x.gguf"))
    assert missing.resolve() == "ollama" and missing.status()["status"] == "unavailable"
    local = LLMSelector(LLMConfig("local", ollama_host=dead, local_model_path=tmp_path / "x.gguf"))
    st = local.status()
    assert st["backend"] == "local" and st["status"] == "unavailable" and "x.gguf" in st["error"]
    with pytest.raises(ValueError, match="needs WMPLAN_OPENAI_BASE_URL"):
        LLMConfig("openai")
    with pytest.raises(ValueError, match="unknown LLM backend"):
        LLMConfig("gpt")
