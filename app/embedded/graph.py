"""The embedded knowledge-graph default: an ArcadeDB server (``arcadedb-embedded`` wheel: its
bundled JRE and jars) as a child process speaking Bolt on loopback, data under
``<data_dir>/arcadedb``. A second process on the same data dir attaches to the running server
(``server.json`` records its port and pid); the process that started it stops it at exit, and
:mod:`app.embedded.graph_sitter` stops it if that process is killed."""

from __future__ import annotations

import atexit
import contextlib
import json
import logging
import os
import secrets
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger("wmplan.embedded")
DATABASE = "wmplan"
USER = "root"
START_TIMEOUT_S = 90.0
BOLT_PLUGIN = "Bolt:com.arcadedb.bolt.BoltProtocolPlugin"


@dataclass(frozen=True)
class EmbeddedGraph:
    uri: str
    user: str
    password: str
    database: str
    pid: int


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _answers(port: int) -> bool:
    with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
        return True
    return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _database_ready(port: int, password: str) -> bool:
    """The default database is created after the Bolt listener starts: wait for it."""
    from neo4j import GraphDatabase
    from neo4j.exceptions import Neo4jError

    try:
        with GraphDatabase.driver(f"bolt://127.0.0.1:{port}", auth=(USER, password)) as d:
            d.execute_query("RETURN 1 AS one", database_=DATABASE)
        return True
    except (Neo4jError, OSError):
        return False
    except Exception:  # noqa: BLE001 (driver errors while the server is starting)
        return False


def start_graph(data_dir: Path) -> EmbeddedGraph:
    """Start (or attach to) the embedded ArcadeDB; returns how to reach it over Bolt."""
    import arcadedb_embedded

    root = Path(data_dir).resolve() / "arcadedb"
    root.mkdir(parents=True, exist_ok=True)
    pw_file = root / ".root-password"
    if not pw_file.exists():
        pw_file.write_text(secrets.token_urlsafe(24))
        pw_file.chmod(0o600)
    password = pw_file.read_text().strip()
    info_file = root / "server.json"
    if info_file.exists():
        with contextlib.suppress(ValueError, KeyError, OSError):
            info = json.loads(info_file.read_text())
            if _alive(info["pid"]) and _answers(info["bolt_port"]):
                return EmbeddedGraph(
                    f"bolt://127.0.0.1:{info['bolt_port']}", USER, password, DATABASE, info["pid"]
                )
    pkg = Path(arcadedb_embedded.__file__).resolve().parent
    bolt, http = _free_port(), _free_port()
    cmd = [
        str(pkg / "jre" / "bin" / "java"),
        "-Xmx512m",
        "-cp",
        str(pkg / "jars" / "*"),
        f"-Darcadedb.server.rootPath={root}",
        f"-Darcadedb.server.rootPassword={password}",
        f"-Darcadedb.server.plugins={BOLT_PLUGIN}",
        f"-Darcadedb.bolt.port={bolt}",
        "-Darcadedb.bolt.host=127.0.0.1",
        "-Darcadedb.server.httpIncomingHost=127.0.0.1",
        f"-Darcadedb.server.httpIncomingPort={http}",
        f"-Darcadedb.server.defaultDatabases={DATABASE}[{USER}]",
        "com.arcadedb.server.ArcadeDBServer",
    ]
    logf = open(root / "server.log", "ab")  # noqa: SIM115 (the child keeps it)
    sitter = [sys.executable, "-m", "app.embedded.graph_sitter", str(os.getpid())]
    proc = subprocess.Popen(
        sitter + cmd,
        stdout=logf,
        stderr=subprocess.STDOUT,
        cwd=root,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while not (_answers(bolt) and _database_ready(bolt, password)):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            tail = (root / "server.log").read_text(errors="replace")[-1500:]
            raise RuntimeError(
                f"embedded ArcadeDB did not start (see {root / 'server.log'}):\n{tail}"
            )
        time.sleep(0.2)
    info_file.write_text(json.dumps({"pid": proc.pid, "bolt_port": bolt, "http_port": http}))
    atexit.register(_stop, proc, info_file)
    log.info("embedded ArcadeDB (Bolt) on 127.0.0.1:%d, data in %s", bolt, root)
    return EmbeddedGraph(f"bolt://127.0.0.1:{bolt}", USER, password, DATABASE, proc.pid)


def _stop(proc: subprocess.Popen, info_file: Path) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
    with contextlib.suppress(OSError):
        info_file.unlink()
