"""Replan load: vessels posting telemetry at a fixed rate to a live service, each for its own
plan with its own vessel key (as a fleet would), latencies and errors counted."""

from __future__ import annotations

import json
import statistics
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

from app.soak.cluster import Service
from app.soak.scale_out import ENV, post_all, wait_done

MISSION = {
    "platform": "asv",
    "start": [0.0, 0.0, 0.0],
    "goal": [8.0, 2.0],
    "boxes": [{"center": [4.0, -1.5], "half": [0.6, 0.6]}],
    "options": {"use_llm": False, "budget": {"cd_rounds": 4, "adam_iters": 2}},
}


def _percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def replan_load(svc: Service, vessels: int, rate_hz: float, duration_s: float) -> dict:
    """``vessels`` vessels, each posting a report every ``1 / rate_hz`` s (or at once when the
    previous answer was later) for ``duration_s``: requests/s answered, p50 / p99 latency (ms)
    and errors (any answer but 200, or none)."""
    keys, pids = [], []
    for i in range(vessels):
        vid = f"load-{i}"
        keys.append(
            json.loads(svc.cli("keys", "create", "--role", "vessel", "--vehicle", vid, "--json"))[
                "key"
            ]
        )
        pids += post_all(svc, [{**MISSION, "vehicle_id": vid}])
    docs = wait_done(svc, pids, 900)
    bad = [d for d in docs.values() if d["status"] != "succeeded"]
    if bad:
        raise RuntimeError(f"load plans did not succeed: {bad[0]}")
    lat: list[float] = []
    errors: dict[str, int] = {}
    lock = threading.Lock()
    stop_at = time.perf_counter() + duration_s

    def vessel(k: int) -> None:
        h = {"Authorization": f"Bearer {keys[k]}"}
        seq, nxt = 0, time.perf_counter() + k / (vessels * rate_hz)  # spread the first reports
        with httpx.Client(base_url=svc.url, timeout=30, headers=h) as c:
            while (now := time.perf_counter()) < stop_at:
                if now < nxt:
                    time.sleep(nxt - now)
                nxt += 1.0 / rate_hz
                seq += 1
                body = {
                    "step_index": 0,
                    "seq": seq,
                    "timestamp": datetime.now(UTC).isoformat(),
                    "state": [
                        0.3 + 0.01 * (seq % 7),
                        0.05,
                        0.05,
                        0.5,
                        0.0,
                        0.0,
                        20.0,
                        20.0,
                        0.99,
                        0.0,
                    ],
                }
                t0 = time.perf_counter()
                try:
                    code = str(c.post(f"/v1/plans/{pids[k]}/replan", json=body).status_code)
                except httpx.HTTPError as exc:
                    code = type(exc).__name__
                dt = time.perf_counter() - t0
                with lock:
                    if code == "200":
                        lat.append(dt)
                    else:
                        errors[code] = errors.get(code, 0) + 1

    threads = [threading.Thread(target=vessel, args=(k,)) for k in range(vessels)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {
        "vessels": vessels,
        "rate_hz_each": rate_hz,
        "offered_per_s": vessels * rate_hz,
        "duration_s": duration_s,
        "answered": len(lat),
        "answered_per_s": round(len(lat) / wall, 2),
        "p50_ms": round(1000 * statistics.median(lat), 1) if lat else None,
        "p99_ms": round(1000 * _percentile(lat, 0.99), 1) if lat else None,
        "errors": errors,
    }


def _warm(models: dict, compile_: bool) -> bool:
    """The service's rollouts run as the load wants them: compiled, or on step kernels."""
    want = "compiled" if compile_ else "kernel"
    return all(r == want for r in models["rollouts"].values())


def load_command(
    vessels: int, rate_hz: float, duration_s: float, compile_: bool, workdir: Path | None = None
) -> dict:
    """``wmplan load-replan`` (and the soak's load section): a fresh ``wmplan serve`` under
    ``workdir`` (default a new temporary folder), waited for until its rollouts run on step
    kernels (or compiled, with ``compile_``), then :func:`replan_load` against it."""
    workdir = workdir or Path(tempfile.mkdtemp(prefix="wmplan-load-"))
    env = {**ENV, "WMPLAN_COMPILE": "1" if compile_ else "0", "WMPLAN_KERNELS": "1"}
    svc = Service(workdir, env)
    try:
        t0 = time.perf_counter()
        while not _warm(svc.http.get("/readyz").json()["checks"]["models"], compile_):
            time.sleep(2.0)
        warm = round(time.perf_counter() - t0, 1)
        return {
            **replan_load(svc, vessels, rate_hz, duration_s),
            "compiled": compile_,
            "warm_up_s": warm,
        }
    finally:
        svc.close()
