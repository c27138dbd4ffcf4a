"""A fresh service with no Ollama plans with the embedded local model (a real forward pass of
SmolLM2-135M), and the plan and ``/readyz`` say which backend and model answered."""

from __future__ import annotations

import socket

import pytest

from app.jobs.plan import run_plan
from services.llm.local import missing_parts
from tests.integration.service.conftest import ASV_MISSION, Api

pytestmark = pytest.mark.skipif(bool(missing_parts()), reason=f"local LLM: {missing_parts()}")


def test_with_no_ollama_the_plan_asks_the_local_model(api: Api) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        dead = f"http://127.0.0.1:{s.getsockname()[1]}"
    st = api.rt.settings
    st.llm_backend, st.ollama_host, st.llm_deadline_s = "auto", dead, 180.0
    api.rt.prepare_llm()  # what serve and worker do at start: the load begins off any request
    assert api.rt.llm.local().status()["state"] in ("loading", "ready")
    body = {**ASV_MISSION, "options": {**ASV_MISSION["options"], "use_llm": True}}
    r = api.client.post("/v1/missions", json=body, headers=api.h("operator"))
    assert r.status_code == 202, r.text
    pid = r.json()["id"]
    run_plan(api.rt, pid)
    plan = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()
    assert plan["status"] == "succeeded", plan
    llm = plan["llm"]
    assert llm["status"] == "ok" and llm["backend"] == "local", llm
    assert llm["model"] == "SmolLM2-135M-Instruct.Q4_1" and llm["raw"].startswith('{"steps":[')
    assert plan["candidates"][0]["source"] == "llm"
    ready = api.client.get("/readyz").json()["checks"]["llm"]
    assert ready["backend"] == "local" and ready["status"] == "ok"
    assert ready["load"]["state"] == "ready" and ready["load"]["load_s"] > 0
