"""``wmplan serve`` / ``wmplan worker``: start the runtime, then the API and/or a worker."""

from __future__ import annotations

import asyncio
import logging
import sys
import threading

from app.auth import count_keys, create_key
from app.runtime import Runtime
from app.settings import Settings

log = logging.getLogger("wmplan")


def _logging() -> None:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")  # fmt: skip
    logging.getLogger("procrastinate").setLevel(logging.WARNING)


def _first_key(rt: Runtime) -> None:
    """On a fresh database, create an operator key and print it (once, on stdout)."""
    if count_keys(rt.db) == 0:
        _, key = create_key(rt.db, "operator", name="first operator key")
        print(f"wmplan: created the first operator API key (shown once): {key}", flush=True)


class _WorkerThread(threading.Thread):
    """A Procrastinate worker on its own event loop, inside the API process."""

    def __init__(self, rt: Runtime) -> None:
        super().__init__(name="wmplan-worker", daemon=True)
        self.rt = rt
        self.loop: asyncio.AbstractEventLoop | None = None
        self.task: asyncio.Task | None = None

    def run(self) -> None:
        from app.queue import run_worker

        self.loop = asyncio.new_event_loop()
        self.task = self.loop.create_task(run_worker(self.rt, install_signal_handlers=False))
        try:
            self.loop.run_until_complete(self.task)
        except asyncio.CancelledError:
            pass
        except Exception:
            log.exception("the in-process worker stopped")

    def stop(self, timeout: float = 10.0) -> None:
        if self.loop is not None and self.task is not None:
            self.loop.call_soon_threadsafe(self.task.cancel)
        self.join(timeout)


def _start_graph_in_background(rt: Runtime) -> None:
    """Open the graph (start the embedded ArcadeDB) now, not in the first map job; a failure
    is logged and shows in /readyz, and map jobs retry it."""

    def run() -> None:
        try:
            rt.graph().ping()
        except Exception as exc:  # noqa: BLE001 (reported, not fatal: planning needs no graph)
            logging.getLogger("wmplan").warning("knowledge graph unavailable: %s", exc)

    threading.Thread(target=run, name="wmplan-graph", daemon=True).start()


def serve(host: str, port: int, with_worker: bool = True) -> int:
    import uvicorn

    from app.api import create_app

    _logging()
    st = Settings()
    rt = Runtime.start(st)
    _first_key(rt)
    rt.warm_up_in_background()
    _start_graph_in_background(rt)
    worker = None
    if with_worker:
        worker = _WorkerThread(rt)
        worker.start()
    where = f"embedded PostgreSQL under {st.data_dir}" if rt.embedded else "WMPLAN_DATABASE_URL"
    print(f"wmplan: serving http://{host}:{port} (database: {where}; "
          f"worker: {'in-process' if with_worker else 'none'})", flush=True)  # fmt: skip
    try:
        uvicorn.run(create_app(rt), host=host, port=port, log_level="warning")
    finally:
        if worker is not None:
            worker.stop()
        rt.db.dispose()
    return 0


def worker(metrics_port: int | None = None) -> int:
    from app.queue import run_worker

    _logging()
    if metrics_port:  # plan latency, LLM fallbacks ... of this process, for Prometheus
        from prometheus_client import start_http_server

        start_http_server(metrics_port)
        log.info("worker metrics on :%d/metrics", metrics_port)
    rt = Runtime.start(Settings())
    rt.warm_up_in_background()
    print("wmplan: worker running (Ctrl-C to stop)", flush=True)
    asyncio.run(run_worker(rt))
    return 0


def keys_create(role: str, vehicle: str | None, name: str, as_json: bool) -> int:
    import json

    rt = Runtime.start(Settings())
    try:
        row, key = create_key(rt.db, role, vehicle, name)
    except ValueError as exc:
        print(f"wmplan: {exc}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps({"id": row.id, "role": role, "vehicle_id": vehicle, "key": key}))
    else:
        print(f"{role} key{' for ' + vehicle if vehicle else ''} (shown once): {key}")
    return 0
