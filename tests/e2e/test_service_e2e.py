"""End to end over real HTTP: ``wmplan serve`` (uvicorn + in-process worker + embedded
PostgreSQL) in a subprocess, an Ollama stand-in speaking the real protocol, and a worker
killed with SIGKILL in the middle of a plan."""

from __future__ import annotations

import json
import signal
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
import pytest

from app.soak.cluster import Service, Workers
from app.soak.ollama_stub import OllamaStub
from tests.conftest import stop_embedded

MISSION = {
    "platform": "asv",
    "vehicle_id": "bb1",
    "name": "e2e-leg",
    "start": [0.0, 0.0, 0.0],
    "goal": [6.0, 1.5],
    "boxes": [{"center": [3.0, -1.5], "half": [0.6, 0.6], "label": "buoy"}],
    "options": {"use_llm": True, "budget": {"cd_rounds": 3, "adam_iters": 2}},
}
SKELETON = json.dumps(
    {"steps": [{"macro": "turn_left", "duration": 0.4}, {"macro": "move_forward", "duration": 6.0}]}
)


def _now() -> str:
    return datetime.now(UTC).isoformat()


def _service(tmp: Path, ollama: str, *args: str, first_start: bool = True) -> Service:
    env = {
        "WMPLAN_OLLAMA_HOST": ollama,
        "WMPLAN_HEARTBEAT_S": "1",
        "WMPLAN_STALLED_AFTER_S": "4",
        "WMPLAN_COMPILE": "0",
    }
    return Service(tmp, env, *args, first_start=first_start)


def _close(svc: Service) -> None:
    svc.close()
    stop_embedded(svc.workdir / "var" / "postgres")  # in case a test left it running


def _cli_key(svc: Service, role: str, vehicle: str) -> str:
    return json.loads(svc.cli("keys", "create", "--role", role, "--vehicle", vehicle, "--json"))[
        "key"
    ]


@pytest.fixture
def ollama():
    with OllamaStub() as f:
        yield f


def _wait(http: httpx.Client, pid: str, pred, timeout: float = 240.0) -> dict:
    deadline = time.time() + timeout
    while time.time() < deadline:
        doc = http.get(f"/v1/plans/{pid}").json()
        if pred(doc):
            return doc
        time.sleep(0.2)
    raise AssertionError(f"plan never got there: {doc}")


def test_mission_to_replans_over_http(tmp_path: Path, ollama: OllamaStub) -> None:
    ollama.answers = [SKELETON]
    svc = _service(tmp_path, ollama.url)
    try:
        http = svc.http
        r = http.post("/v1/missions", json=MISSION, headers={"Idempotency-Key": "e2e-1"})
        assert r.status_code == 202, r.text
        pid = r.json()["id"]
        assert r.headers["Location"] == f"/v1/plans/{pid}"
        events = []
        with http.stream("GET", f"/v1/plans/{pid}/events", timeout=240) as s:
            for line in s.iter_lines():
                if line.startswith("data: "):
                    events.append(json.loads(line[6:]))
        statuses = [e["status"] for e in events]
        assert statuses[-1] == "succeeded" and "running" in statuses, statuses
        phases = {e["progress"]["phase"] for e in events}
        assert {"uniform_scale", "coordinate_descent"} & phases, phases
        plan = http.get(f"/v1/plans/{pid}").json()
        assert plan["llm"]["status"] == "ok" and plan["llm"]["model"] == "gemma4:26b"
        assert any(c["source"] == "llm" for c in plan["candidates"])
        assert ollama.chat_calls == 1
        vessel = _cli_key(svc, "vessel", "bb1")
        vh = {"Authorization": f"Bearer {vessel}"}
        state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        for i in range(len(plan["steps"])):
            state = [state[0] + 2.0, state[1] + 0.5, *state[2:]]
            rep = {"step_index": i, "seq": i + 1, "timestamp": _now(), "state": state}
            d = http.post(f"/v1/plans/{pid}/replan", json=rep, headers=vh)
            assert d.status_code == 200, d.text
            d = d.json()
            assert d["accepted"] in (True, False) and "reason" in d
            assert len(d["remaining_steps"]) == len(plan["steps"]) - i - 1
        assert ollama.chat_calls == 1  # never on replan
        page = http.get("/v1/plans")
        tag = page.headers["ETag"]
        assert http.get("/v1/plans", headers={"If-None-Match": tag}).status_code == 304
        again = http.post("/v1/missions", json=MISSION, headers={"Idempotency-Key": "e2e-1"})
        assert again.json()["id"] == pid
        assert "wmplan_replan_decisions_total" in http.get("/metrics").text
    finally:
        _close(svc)


def test_sigkilled_worker_job_is_recovered(tmp_path: Path, ollama: OllamaStub) -> None:
    ollama.answers = [SKELETON]
    svc = _service(tmp_path, ollama.url, "--no-worker")
    pool = Workers(svc)
    try:
        slow = {
            **MISSION,
            "options": {"use_llm": True, "budget": {"cd_rounds": 12, "adam_iters": 6}},
        }
        pid = svc.http.post("/v1/missions", json=slow).json()["id"]
        ready = svc.http.get("/readyz")  # --no-worker: nobody would plan it
        assert ready.status_code == 503 and ready.json()["checks"]["workers"]["alive"] == 0
        w1 = pool.start()
        _wait(svc.http, pid, lambda d: d["status"] == "running" and d["llm"] is not None)
        w1.send_signal(signal.SIGKILL)  # mid-plan: after the LLM answer, before the result
        w1.wait(10)
        assert svc.http.get(f"/v1/plans/{pid}").json()["status"] == "running"
        pool.start()
        done = _wait(svc.http, pid, lambda d: d["status"] in ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 2
        assert ollama.chat_calls == 1  # the persisted answer was reused
        assert svc.http.get("/readyz").json()["checks"]["workers"]["alive"] >= 1
    finally:
        pool.close()
        _close(svc)


def _postmaster(tmp: Path) -> int:
    return int((tmp / "var" / "postgres" / "postmaster.pid").read_text().split()[0])


def _gone(pid: int, timeout: float = 20.0) -> bool:
    import psutil

    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.2)
    return False


def test_the_embedded_database_stops_however_the_service_ends(
    tmp_path: Path, ollama: OllamaStub
) -> None:
    svc = _service(tmp_path, ollama.url)
    try:
        pm = _postmaster(tmp_path)
        svc.proc.send_signal(signal.SIGKILL)
        svc.proc.wait(10)
        assert _gone(pm), "the embedded PostgreSQL outlived a SIGKILLed service"
        again = _service(tmp_path, ollama.url, first_start=False)  # the dead pid is forgotten
        assert again.http.get("/healthz").status_code == 200
        pm = _postmaster(tmp_path)
        again.close()
        assert _gone(pm), "the embedded PostgreSQL outlived a clean exit after a SIGKILL"
    finally:
        _close(svc)
