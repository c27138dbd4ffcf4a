"""A hung or dead LLM never holds a plan past its deadline: the plan falls back to the
geometric skeletons and says so, counts the wait in its timings, a cancel ends the wait, and
after repeated failures the circuit breaker skips the call."""

from __future__ import annotations

import threading
import time

from app.db import Plan
from app.jobs.plan import run_plan
from app.soak.ollama_stub import OllamaStub
from tests.integration.service.conftest import ASV_MISSION, Api

WITH_LLM = {**ASV_MISSION, "options": {**ASV_MISSION["options"], "use_llm": True}}


def _plan(api: Api) -> str:
    r = api.client.post("/v1/missions", json=WITH_LLM, headers=api.h("operator"))
    assert r.status_code == 202, r.text
    return r.json()["id"]


def _get(api: Api, pid: str) -> dict:
    return api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()


def test_a_hung_llm_times_out_then_the_breaker_skips_it(api: Api) -> None:
    st = api.rt.settings
    st.llm_deadline_s, st.llm_breaker_failures, st.llm_breaker_cooldown_s = 1.0, 2, 300.0
    with OllamaStub() as srv:
        st.ollama_host = srv.url
        srv.answers = [("sleep", 20)] * 5  # accepts, never answers in time
        for _ in range(3):
            pid = _plan(api)
            run_plan(api.rt, pid)
            plan = _get(api, pid)
            assert plan["status"] == "succeeded", plan
            assert all(c["source"] != "llm" for c in plan["candidates"])
            assert plan["timings"]["total_s"] == plan["plan_time_s"]
        assert srv.chat_calls == 2  # the third plan never asked
    skipped = _get(api, pid)  # the last plan: skipped by the open breaker
    assert skipped["llm"]["status"] == "skipped" and "circuit breaker" in skipped["llm"]["reason"]
    with api.rt.db.session() as s:
        timed = [p for p in s.query(Plan).all() if p.llm["status"] == "timeout"]
    assert len(timed) == 2
    assert all(p.result["timings"]["llm_wait_s"] >= 1.0 for p in timed)
    assert all("deadline of 1 s" in p.llm["detail"]["reason"] for p in timed)
    assert skipped["timings"]["llm_wait_s"] == 0.0  # no wait behind an open breaker
    ready = api.client.get("/readyz").json()["checks"]["llm"]
    assert ready["breaker"]["state"] == "open"


def test_cancelling_a_plan_stuck_in_the_llm_call_frees_the_worker(api: Api) -> None:
    api.rt.settings.llm_deadline_s = 30.0
    with OllamaStub() as srv:
        api.rt.settings.ollama_host = srv.url
        srv.answers = [("sleep", 20)]
        pid = _plan(api)
        t = threading.Thread(target=run_plan, args=(api.rt, pid))
        t.start()
        while srv.chat_calls == 0:
            time.sleep(0.05)
        t0 = time.perf_counter()
        r = api.client.post(f"/v1/plans/{pid}/cancel", headers=api.h("operator"))
        assert r.status_code == 200
        t.join(5)
        assert not t.is_alive()
        print(f"worker free {time.perf_counter() - t0:.2f} s after the cancel")
    assert _get(api, pid)["status"] == "cancelled"
