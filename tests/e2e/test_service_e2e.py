"""End to end over real HTTP: ``wmplan serve`` (uvicorn + in-process worker + embedded
PostgreSQL) in a subprocess, an Ollama stand-in speaking the real protocol, and a worker
killed with SIGKILL in the middle of a plan."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
import pytest

from app.soak.ollama_stub import OllamaStub
from tests.conftest import stop_embedded

ROOT = Path(__file__).resolve().parents[2]
MISSION = {
    "platform": "asv", "vehicle_id": "bb1", "name": "e2e-leg",
    "start": [0.0, 0.0, 0.0], "goal": [6.0, 1.5],
    "boxes": [{"center": [3.0, -1.5], "half": [0.6, 0.6], "label": "buoy"}],
    "options": {"use_llm": True, "budget": {"cd_rounds": 3, "adam_iters": 2}},
}  # fmt: skip
SKELETON = json.dumps({"steps": [{"macro": "turn_left", "duration": 0.4},
                                 {"macro": "move_forward", "duration": 6.0}]})  # fmt: skip


def _now() -> str:
    return datetime.now(UTC).isoformat()


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(tmp: Path, ollama: str) -> dict:
    return {**os.environ, "WMPLAN_DATA_DIR": str(tmp / "var"), "WMPLAN_OLLAMA_HOST": ollama,
            "WMPLAN_HEARTBEAT_S": "1", "WMPLAN_STALLED_AFTER_S": "4", "WMPLAN_COMPILE": "0",
            "PYTHONUNBUFFERED": "1"}  # fmt: skip


def _wmplan(*args: str) -> list[str]:
    return [sys.executable, "-m", "app.cli", *args]


class Service:
    def __init__(self, tmp: Path, ollama: str, *args: str, first_start: bool = True) -> None:
        self.port = _port()
        self.env = _env(tmp, ollama)
        self.tmp = tmp
        self.log = open(tmp / "serve.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(_wmplan("serve", "--port", str(self.port), *args),
                                     cwd=ROOT, env=self.env, stdout=subprocess.PIPE,
                                     stderr=self.log, text=True)  # fmt: skip
        self.key = None
        deadline = time.time() + 120
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise AssertionError("serve exited: " + (tmp / "serve.log").read_text()[-2000:])
            if m := re.search(r"(wmp_[A-Za-z0-9_-]+)", line):
                self.key = m.group(1)
            if "serving http" in line:
                break
        assert self.key or not first_start, "no operator key printed on first start"
        self.url = f"http://127.0.0.1:{self.port}"
        self.http = httpx.Client(base_url=self.url, timeout=30,
                                 headers={"Authorization": f"Bearer {self.key}"})  # fmt: skip
        for _ in range(100):
            try:
                if self.http.get("/healthz").status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)

    def cli_key(self, role: str, vehicle: str) -> str:
        out = subprocess.run(_wmplan("keys", "create", "--role", role, "--vehicle", vehicle,
                                     "--json"), cwd=ROOT, env=self.env, capture_output=True,
                             text=True, check=True)  # fmt: skip
        return json.loads(out.stdout)["key"]

    def close(self) -> None:
        self.http.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        stop_embedded(self.tmp / "var" / "postgres")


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
    svc = Service(tmp_path, ollama.url)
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
        vessel = svc.cli_key("vessel", "bb1")
        vh = {"Authorization": f"Bearer {vessel}"}
        state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        for i in range(len(plan["steps"])):
            state = [state[0] + 2.0, state[1] + 0.5, *state[2:]]
            rep = {"step_index": i, "seq": i + 1, "timestamp": _now(),
                   "state": state}  # fmt: skip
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
        svc.close()


def test_sigkilled_worker_job_is_recovered(tmp_path: Path, ollama: OllamaStub) -> None:
    ollama.answers = [SKELETON]
    svc = Service(tmp_path, ollama.url, "--no-worker")
    workers: list[subprocess.Popen] = []
    wlog = open(tmp_path / "worker.log", "w")  # noqa: SIM115

    def start_worker() -> subprocess.Popen:
        p = subprocess.Popen(_wmplan("worker"), cwd=ROOT, env=svc.env, stdout=wlog,
                             stderr=wlog)  # fmt: skip
        workers.append(p)
        return p

    try:
        slow = {**MISSION, "options": {"use_llm": True,
                                       "budget": {"cd_rounds": 12, "adam_iters": 6}}}  # fmt: skip
        pid = svc.http.post("/v1/missions", json=slow).json()["id"]
        ready = svc.http.get("/readyz")  # --no-worker: nobody would plan it
        assert ready.status_code == 503 and ready.json()["checks"]["workers"]["alive"] == 0
        w1 = start_worker()
        _wait(svc.http, pid, lambda d: d["status"] == "running" and d["llm"] is not None)
        w1.send_signal(signal.SIGKILL)  # mid-plan: after the LLM answer, before the result
        w1.wait(10)
        assert svc.http.get(f"/v1/plans/{pid}").json()["status"] == "running"
        start_worker()
        done = _wait(svc.http, pid, lambda d: d["status"] in ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 2
        assert ollama.chat_calls == 1  # the persisted answer was reused
        assert svc.http.get("/readyz").json()["checks"]["workers"]["alive"] >= 1
    finally:
        for p in workers:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
        wlog.close()
        svc.close()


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
    svc = Service(tmp_path, ollama.url)
    try:
        pm = _postmaster(tmp_path)
        svc.proc.send_signal(signal.SIGKILL)
        svc.proc.wait(10)
        assert _gone(pm), "the embedded PostgreSQL outlived a SIGKILLed service"
        again = Service(tmp_path, ollama.url, first_start=False)  # the dead pid is forgotten
        assert again.http.get("/healthz").status_code == 200
        pm = _postmaster(tmp_path)
        again.http.close()
        again.proc.send_signal(signal.SIGTERM)
        again.proc.wait(30)
        again.log.close()
        assert _gone(pm), "the embedded PostgreSQL outlived a clean exit after a SIGKILL"
    finally:
        svc.close()
