"""Replan load benchmark (not a test): ``python -m app.replan_load [--clients N] [--requests M]``.

Starts ``wmplan serve`` on embedded defaults in a temporary folder, plans one ASV mission per
client (small budget, no LLM), then each client posts ``M`` telemetry reports for its own plan
(increasing ``seq``, cycling over the plan's steps, measured state jittered around the start)
as fast as the server answers, after the server compiled its rollout step (unless
``WMPLAN_COMPILE=0``). Prints requests/s and p50 / p99 latency.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

MISSION = {
    "platform": "asv", "vehicle_id": "bb-load", "start": [0.0, 0.0, 0.0], "goal": [8.0, 2.0],
    "boxes": [{"center": [4.0, -1.5], "half": [0.6, 0.6]}],
    "options": {"use_llm": False, "budget": {"cd_rounds": 4, "adam_iters": 2}},
}  # fmt: skip


def _now() -> str:
    return datetime.now(UTC).isoformat()


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=2)
    ap.add_argument("--requests", type=int, default=30, help="per client")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="wmplan-load-"))
    port = _port()
    env = {**os.environ, "WMPLAN_DATA_DIR": str(tmp / "var"),
           "WMPLAN_OLLAMA_HOST": "http://127.0.0.1:9"}  # fmt: skip
    cli = [sys.executable, "-m", "app.cli"]
    log = open(tmp / "serve.log", "w")  # noqa: SIM115 (lives as long as the server)
    srv = subprocess.Popen(
        [*cli, "serve", "--port", str(port)], env=env, text=True, stdout=subprocess.PIPE, stderr=log
    )
    key = None
    for line in srv.stdout:
        if m := re.search(r"(wmp_[A-Za-z0-9_-]+)", line):
            key = m.group(1)
        if "serving http" in line:
            break
    try:
        vessel = json.loads(subprocess.run(
            [*cli, "keys", "create", "--role", "vessel", "--vehicle", "bb-load", "--json"],
            env=env, capture_output=True, text=True, check=True).stdout)["key"]  # fmt: skip
        op = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=600,
                          headers={"Authorization": f"Bearer {key}"})  # fmt: skip
        time.sleep(1.0)
        pids = [op.post("/v1/missions", json=MISSION).json()["id"] for _ in range(args.clients)]
        for pid in pids:
            while (doc := op.get(f"/v1/plans/{pid}").json())["status"] in ("queued", "running"):
                time.sleep(0.5)
            assert doc["status"] == "succeeded", doc
        n_steps = len(doc["steps"])
        if os.environ.get("WMPLAN_COMPILE", "1") not in ("0", "false"):  # measure warm
            deadline = time.time() + 300
            while "compiled the asv" not in (tmp / "serve.log").read_text():
                if time.time() > deadline:
                    raise SystemExit("the server never finished compiling; see serve.log")
                time.sleep(1.0)
        lat: list[float] = []
        codes: dict[int, int] = {}
        lock = threading.Lock()

        def client(pid: str, k: int) -> None:
            h = {"Authorization": f"Bearer {vessel}"}
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=600) as c:
                for i in range(args.requests):
                    x = 0.5 * (i % n_steps) + 0.05 * k
                    # step 0 re-reported: every request replans the same remaining steps
                    body = {"step_index": 0, "seq": i + 1,
                            "timestamp": _now(),
                            "state": [x, 0.1, 0.05, 0.5, 0.0, 0.0, 20.0, 20.0, 0.99,
                                      0.0]}  # fmt: skip
                    t0 = time.perf_counter()
                    r = c.post(f"/v1/plans/{pid}/replan", json=body, headers=h)
                    dt = time.perf_counter() - t0
                    with lock:
                        lat.append(dt)
                        codes[r.status_code] = codes.get(r.status_code, 0) + 1

        t0 = time.perf_counter()
        ths = [threading.Thread(target=client, args=(p, k)) for k, p in enumerate(pids)]
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        wall = time.perf_counter() - t0
        lat.sort()
        out = {"clients": args.clients, "requests": len(lat), "status_codes": codes,
               "requests_per_s": len(lat) / wall, "p50_s": statistics.median(lat),
               "p99_s": lat[min(len(lat) - 1, int(0.99 * len(lat)))],
               "plan_steps": n_steps}  # fmt: skip
        if args.json:
            print(json.dumps(out))
        else:
            print(f"replan load: {out['requests']} requests from {args.clients} clients in "
                  f"{wall:.1f} s -> {out['requests_per_s']:.2f} req/s, p50 {out['p50_s']:.3f} s, "
                  f"p99 {out['p99_s']:.3f} s, status {codes}")  # fmt: skip
    finally:
        srv.terminate()
        srv.wait(30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
