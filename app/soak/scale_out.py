"""Scale-out on the existing engine: one API, several ``wmplan worker`` processes on one
PostgreSQL, workers SIGKILLed mid-plan and restarted; every plan must finish exactly once.

"Exactly once" is checked from each plan's ``attempts`` (one per job run that started it): a
plan hit by k kills must end ``succeeded`` with ``attempts == k + 1``. More would mean two
workers ran the same job (a stalled job retried twice); fewer, a kill that went unrecorded.
"""

from __future__ import annotations

import random
import statistics
import time
from datetime import datetime
from pathlib import Path

from app.soak.cluster import Service, Workers
from services.scenarios.generated import generated_missions

# Phase-1-only plans (the uniform scale search): ~5 s each eager on a 2-core CPU, so that a
# soak's minutes go to faults and recoveries rather than to optimizing.
PLANNER = "uniform"
# Rate limits out of the way (one client drives many principals from one address here; the
# limits have tests of their own). Heartbeats every second; a worker is judged dead after 10 s
# of silence: at 4 s, a live worker starved of CPU (two workers, the API and a restarting
# worker's imports on two cores) missed its heartbeats and its job ran twice (soak, 2026-12-24).
ENV = {
    "WMPLAN_COMPILE": "0",
    "WMPLAN_KERNELS": "0",  # eager, as the timings above assume (no 20-50 s build per start)
    "WMPLAN_HEARTBEAT_S": "1",
    "WMPLAN_STALLED_AFTER_S": "10",
    "WMPLAN_LLM_BACKEND": "ollama",  # the LLM faults are Ollama's (a stand-in); no local model
    "WMPLAN_OLLAMA_HOST": "http://127.0.0.1:9",
    "WMPLAN_RATE_LIMIT_PER_S": "1000",
    "WMPLAN_RATE_LIMIT_BURST": "1000",
    "WMPLAN_ANON_RATE_LIMIT_PER_S": "1000",
    "WMPLAN_ANON_RATE_LIMIT_BURST": "1000",
}
TERMINAL = ("succeeded", "failed", "cancelled")


def mission_bodies(n: int, seed: int) -> list[dict]:
    """``n`` generated ASV missions as API bodies (geometric skeletons, :data:`PLANNER`)."""
    out = []
    for i, m in enumerate(generated_missions("asv", n, seed)):
        out.append(
            {
                "platform": "asv",
                "vehicle_id": f"bb{i % 4}",
                "name": m.name,
                "start": m.start,
                "goal": m.goal,
                "boxes": [b.model_dump() for b in m.boxes],
                "environment": m.environment.model_dump(),
                "planner": PLANNER,
                "options": {"use_llm": False},
            }
        )
    return out


def post_all(svc: Service, bodies: list[dict]) -> list[str]:
    ids = []
    for b in bodies:
        r = svc.http.post("/v1/missions", json=b)
        r.raise_for_status()
        ids.append(r.json()["id"])
    return ids


def plans_now(svc: Service, ids: list[str]) -> dict[str, dict]:
    return {pid: svc.http.get(f"/v1/plans/{pid}").json() for pid in ids}


def wait_workers(svc: Service, n: int, timeout_s: float = 120.0) -> None:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if svc.http.get("/readyz").json()["checks"]["workers"].get("alive", 0) >= n:
            return
        time.sleep(0.5)
    raise RuntimeError(f"{n} workers never heartbeat: " + svc.log_tail())


def wait_done(svc: Service, ids: list[str], timeout_s: float) -> dict[str, dict]:
    deadline = time.time() + timeout_s
    while True:
        docs = plans_now(svc, ids)
        if all(d["status"] in TERMINAL for d in docs.values()) or time.time() > deadline:
            return docs
        time.sleep(0.5)


def epoch_s(iso: str | None) -> float:
    """Epoch seconds of an ISO timestamp; 0 for none."""
    return datetime.fromisoformat(iso).timestamp() if iso else 0.0


def throughput(svc: Service, workers: int, bodies: list[dict], timeout_s: float) -> dict:
    """Plans per minute with ``workers`` workers on one batch (no faults)."""
    pool = Workers(svc)
    try:
        for _ in range(workers):
            pool.start()
        wait_workers(svc, workers)
        t0 = time.perf_counter()
        docs = wait_done(svc, post_all(svc, bodies), timeout_s)
        dt = time.perf_counter() - t0
    finally:
        pool.close()
    done = sum(d["status"] == "succeeded" for d in docs.values())
    return {
        "workers": workers,
        "plans": len(bodies),
        "succeeded": done,
        "seconds": round(dt, 1),
        "plans_per_min": round(60.0 * done / dt, 1),
    }


def killed_run(
    svc: Service, workers: int, bodies: list[dict], kills: int, seed: int, timeout_s: float
) -> dict:
    """Post ``bodies``; ``kills`` times, SIGKILL the worker running a random running plan and
    start a new one; then count what finished, how often, and how fast after its kill."""
    rng = random.Random(seed)
    pool = Workers(svc)
    hits: dict[str, list[float]] = {}  # plan id -> kill times
    try:
        for _ in range(workers):
            pool.start()
        wait_workers(svc, workers)
        ids = post_all(svc, bodies)
        deadline = time.time() + timeout_s
        kills_done = 0
        while kills_done < kills and time.time() < deadline:
            docs = plans_now(svc, ids)
            running = [
                (pid, d["progress"].get("worker"))
                for pid, d in docs.items()
                if d["status"] == "running" and d["progress"].get("worker")
            ]
            if all(d["status"] in TERMINAL for d in docs.values()):
                break
            if running:
                pid, where = rng.choice(running)
                proc = pool.by_pid(int(where.rsplit(":", 1)[1]))
                if proc is not None:
                    proc.kill()
                    proc.wait(10)
                    killed_at = time.time()
                    kills_done += 1
                    # the plan may have finished between the look and the kill: then the
                    # kill hit an idle worker, not this plan
                    after = svc.http.get(f"/v1/plans/{pid}").json()
                    if (
                        after["status"] == "running"
                        or epoch_s(after.get("finished_at")) > killed_at
                    ):
                        hits.setdefault(pid, []).append(killed_at)
                    pool.start()
            time.sleep(rng.uniform(0.5, 2.0))
        docs = wait_done(svc, ids, max(30.0, deadline - time.time()))
    finally:
        pool.close()
    recovery = [
        epoch_s(docs[pid].get("finished_at")) - ts[-1]
        for pid, ts in hits.items()
        if docs[pid].get("finished_at")
    ]
    wrong = {
        pid: d["attempts"]
        for pid, d in docs.items()
        if d["status"] == "succeeded" and d["attempts"] != len(hits.get(pid, [])) + 1
    }
    return {
        "workers": workers,
        "plans": len(ids),
        "kills": kills_done,
        "plans_hit": len(hits),
        "succeeded": sum(d["status"] == "succeeded" for d in docs.values()),
        "failed": sum(d["status"] == "failed" for d in docs.values()),
        "lost": sum(d["status"] not in TERMINAL for d in docs.values()),
        "attempts_not_kills_plus_one": wrong,
        "recovery_s_p50": round(statistics.median(recovery), 1) if recovery else None,
        "recovery_s_max": round(max(recovery), 1) if recovery else None,
    }


def scale_out(
    workdir: Path,
    missions: int = 40,
    kills: int = 10,
    workers: int = 2,
    seed: int = 0,
    measure_throughput: bool = True,
) -> dict:
    """The scale-out figures: throughput at 1 and ``workers`` workers, and the killed run."""
    svc = Service(workdir, ENV, "--no-worker")
    try:
        out: dict = {"missions": missions, "seed": seed, "planner": PLANNER}
        if measure_throughput:
            out["throughput"] = [
                throughput(svc, n, mission_bodies(missions, seed + n), 600)
                for n in sorted({1, workers})
            ]
        out["killed"] = killed_run(svc, workers, mission_bodies(missions, seed), kills, seed, 900)
        return out
    finally:
        svc.close()
