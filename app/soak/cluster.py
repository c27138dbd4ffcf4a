"""Real wmplan processes on loopback: one ``serve`` (API, embedded PostgreSQL) and any number
of ``wmplan worker`` processes joining its queue, each started, killed and restarted at will."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wmplan(*args: str) -> list[str]:
    return [sys.executable, "-m", "app.cli", *args]


class Service:
    """``wmplan serve`` in a subprocess on a free port; ``key`` is the operator key it prints on
    a fresh data directory, ``database_url`` the URL workers join (embedded PostgreSQL)."""

    def __init__(
        self,
        workdir: Path,
        env: dict[str, str],
        *args: str,
        first_start: bool = True,
        timeout_s: float = 120.0,
    ) -> None:
        self.workdir, self.port = workdir, free_port()
        self.env = {
            "WMPLAN_DATA_DIR": str(workdir / "var"),
            "PYTHONUNBUFFERED": "1",
            **os.environ,
            **env,
        }
        self.log = open(workdir / f"serve-{self.port}.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            wmplan("serve", "--port", str(self.port), *args),
            cwd=ROOT,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
        )
        self.key: str | None = None
        self.database_url: str | None = None
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("wmplan serve exited: " + self.log_tail())
            if m := re.search(r"(wmp_[A-Za-z0-9_-]+)", line):
                self.key = m.group(1)
            if m := re.search(r"WMPLAN_DATABASE_URL='([^']+)'", line):
                self.database_url = m.group(1)
                break
        if first_start and not self.key:
            raise RuntimeError("no operator key printed on a fresh data directory")
        self.url = f"http://127.0.0.1:{self.port}"
        self.http = httpx.Client(
            base_url=self.url, timeout=30, headers={"Authorization": f"Bearer {self.key}"}
        )
        for _ in range(200):
            try:
                if self.http.get("/healthz").status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)

    def log_tail(self, n: int = 2000) -> str:
        self.log.flush()
        return (self.workdir / f"serve-{self.port}.log").read_text()[-n:]

    def cli(self, *args: str) -> str:
        """``wmplan ARGS`` against this service's database; its stdout."""
        out = subprocess.run(
            wmplan(*args), cwd=ROOT, env=self.env, capture_output=True, text=True, check=True
        )
        return out.stdout

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def close(self) -> None:
        self.http.close()
        stop(self.proc, 20)
        self.log.close()


class Workers:
    """``wmplan worker`` processes on one service's queue."""

    def __init__(self, service: Service, env: dict[str, str] | None = None) -> None:
        self.env = {**service.env, "WMPLAN_DATABASE_URL": service.database_url or "", **(env or {})}
        self.log = open(service.workdir / "workers.log", "a")  # noqa: SIM115
        self.procs: list[subprocess.Popen] = []

    def start(self) -> subprocess.Popen:
        p = subprocess.Popen(
            wmplan("worker"), cwd=ROOT, env=self.env, stdout=self.log, stderr=self.log
        )
        self.procs.append(p)
        return p

    def alive(self) -> list[subprocess.Popen]:
        return [p for p in self.procs if p.poll() is None]

    def by_pid(self, pid: int) -> subprocess.Popen | None:
        return next((p for p in self.alive() if p.pid == pid), None)

    def close(self) -> None:
        for p in self.procs:
            stop(p, 15)
        self.log.close()


def stop(proc: subprocess.Popen, timeout_s: float) -> None:
    """SIGTERM, then SIGKILL after ``timeout_s``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
