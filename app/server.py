"""``wmplan serve`` / ``wmplan worker``: start the runtime, then the API and/or a worker."""

from __future__ import annotations

import asyncio
import logging
import sys
import threading
from pathlib import Path

from app.auth import count_keys, create_key
from app.embedded.postgres import embedded_exists
from app.runtime import Runtime
from app.settings import Settings

log = logging.getLogger("wmplan")


def _logging() -> None:
    logging.basicConfig(
        level=logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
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
        from app.jobs.queue import run_worker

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
    rt = Runtime.start(st, long_running=True)
    _first_key(rt)
    rt.warm_up_in_background()
    _start_graph_in_background(rt)
    worker = None
    if with_worker:
        threading.Thread(target=rt.prepare_llm, name="wmplan-llm-prepare", daemon=True).start()
        worker = _WorkerThread(rt)
        worker.start()
    where = f"embedded PostgreSQL under {st.data_dir}" if rt.embedded else "WMPLAN_DATABASE_URL"
    print(
        f"wmplan: serving http://{host}:{port} (database: {where}; "
        f"worker: {'in-process' if with_worker else 'none'})",
        flush=True,
    )
    if rt.embedded:  # more workers on this host can join the same queue
        print(f"wmplan: more workers: WMPLAN_DATABASE_URL='{rt.db.url}' wmplan worker", flush=True)
    try:
        uvicorn.run(create_app(rt), host=host, port=port, log_level="warning")
    finally:
        if worker is not None:
            worker.stop()
        rt.db.dispose()
    return 0


def worker(metrics_port: int | None = None) -> int:
    from app.jobs.queue import run_worker

    _logging()
    if metrics_port:  # plan latency, LLM fallbacks ... of this process, for Prometheus
        from prometheus_client import start_http_server

        start_http_server(metrics_port)
        log.info("worker metrics on :%d/metrics", metrics_port)
    rt = Runtime.start(Settings(), long_running=True)
    rt.warm_up_in_background()
    threading.Thread(target=rt.prepare_llm, name="wmplan-llm-prepare", daemon=True).start()
    print("wmplan: worker running (Ctrl-C to stop)", flush=True)
    asyncio.run(run_worker(rt))
    return 0


def _admin_runtime() -> Runtime:
    """The service's database for an admin command, never a new one: with no
    ``WMPLAN_DATABASE_URL``, the embedded database under ``WMPLAN_DATA_DIR`` must exist."""
    st = Settings()
    if not st.database_url and not embedded_exists(st.data_dir):
        raise SystemExit(
            f"wmplan: no wmplan database under {Path(st.data_dir).resolve()}; run "
            "this where `wmplan serve` runs, or set WMPLAN_DATA_DIR (or "
            "WMPLAN_DATABASE_URL) to the service's"
        )
    return Runtime.start(st)


def keys_command(cmd: str, args) -> int:
    """``wmplan keys create|list|revoke`` (``args``: the parsed CLI arguments)."""
    import json

    from app.keys_admin import list_keys, new_key, revoke_key

    rt = _admin_runtime()
    try:
        if cmd == "create":
            try:
                doc = new_key(rt.db, args.role, args.vehicle, args.name, args.expires_in_days)
            except ValueError as exc:
                print(f"wmplan: {exc}", file=sys.stderr)
                return 2
            if args.json:
                print(json.dumps(doc))
            else:
                vehicle = " for " + args.vehicle if args.vehicle else ""
                until = f", expires {doc['expires_at']}" if doc["expires_at"] else ""
                print(f"{args.role} key{vehicle} (shown once{until}): {doc['key']}")
            return 0
        if cmd == "list":
            docs = list_keys(rt.db, include_inactive=args.all)
            if args.json:
                print(json.dumps(docs))
            for d in [] if args.json else docs:
                print(
                    f"{d['id']}  {d['prefix']}...  {d['role']:<8} {d['vehicle_id'] or '-':<16} "
                    f"{d['state']:<8} created {d['created_at'][:19]}  "
                    f"expires {(d['expires_at'] or 'never')[:19]}  {d['name']}"
                )
            return 0
        doc = revoke_key(rt.db, args.id)
        if doc is None:
            print(f"wmplan: no key {args.id!r} (see wmplan keys list)", file=sys.stderr)
            return 2
        print(json.dumps(doc) if args.json else f"revoked {doc['id']} ({doc['prefix']}...)")
        return 0
    finally:
        rt.db.dispose()
