"""The job queue: Procrastinate on the service's PostgreSQL.

Two tasks: ``plan_mission`` (queue ``plans``: plan a stored plan row) and ``ingest_map``
(queue ``maps``: the map pipeline on a stored upload, see ``app.jobs.maps``). Each is deferred
in the same transaction as its row (:func:`defer_plan`, :func:`defer_map`), retried with
backoff on transient errors (database, graph, I/O; an unreachable LLM is not one: the plan
degrades to geometric skeletons and says so), and idempotent: a finished job is left alone, one
whose worker died mid-job runs again from the start, a plan reusing the persisted LLM answer
(one LLM call per mission, whatever the retries). Workers heartbeat; every worker retries the
jobs of workers whose heartbeat stopped (:func:`recover_stalled`), at start and periodically.
"""

from __future__ import annotations

import asyncio
import logging

import procrastinate
import psycopg
from procrastinate import RetryStrategy
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from app.db import libpq_url
from app.jobs.errors import TransientJobError

log = logging.getLogger("wmplan.queue")
QUEUE = "plans"
MAP_QUEUE = "maps"
PLAN_TASK = "wmplan.plan_mission"
MAP_TASK = "wmplan.ingest_map"
RECOVERY_LOCK = 0x776D706C616E  # pg advisory lock key of stalled-job recovery ("wmplan")


RETRY = RetryStrategy(
    max_attempts=4, exponential_wait=2, retry_exceptions={TransientJobError, OperationalError}
)


def plan_mission_task(context: procrastinate.JobContext, plan_id: str) -> None:
    from app.jobs.plan import run_plan

    rt = context.additional_context["runtime"]
    job = context.job
    run_plan(rt, plan_id, attempt=job.attempts, max_attempts=4)


def ingest_map_task(context: procrastinate.JobContext, map_id: str) -> None:
    from app.jobs.maps import run_map

    rt = context.additional_context["runtime"]
    run_map(rt, map_id, attempt=context.job.attempts, max_attempts=4)


def make_app(url: str, sync: bool) -> procrastinate.App:
    """A Procrastinate app on ``url``: sync connector for deferring from request handlers,
    async for workers."""
    if sync:
        conn = procrastinate.SyncPsycopgConnector(conninfo=libpq_url(url), min_size=1, max_size=4)
    else:
        conn = procrastinate.PsycopgConnector(conninfo=libpq_url(url), min_size=1, max_size=4)
    app = procrastinate.App(connector=conn)
    # Registered per app (not a shared Blueprint): each app's task object uses its own manager.
    app.task(name=PLAN_TASK, queue=QUEUE, pass_context=True, retry=RETRY)(plan_mission_task)
    app.task(name=MAP_TASK, queue=MAP_QUEUE, pass_context=True, retry=RETRY)(ingest_map_task)
    return app


def defer_plan(app: procrastinate.App, session: Session, plan_id: str) -> int:
    """Enqueue the plan's job on the session's own connection: it commits (or rolls back) with
    the plan row. Returns the job id."""
    raw = session.connection().connection.driver_connection
    return app.tasks[PLAN_TASK].configure(connection=raw).defer(plan_id=plan_id)


def defer_map(app: procrastinate.App, session: Session, map_id: str) -> int:
    """Enqueue a map ingest with its row (same transaction as :func:`defer_plan`)."""
    raw = session.connection().connection.driver_connection
    return app.tasks[MAP_TASK].configure(connection=raw).defer(map_id=map_id)


async def recover_stalled(app: procrastinate.App, url: str, stalled_after_s: float) -> int:
    """Retry the running jobs of workers silent for ``stalled_after_s``; returns how many.

    One worker at a time (a PostgreSQL advisory lock; the others skip this round), and the
    stalled list is read under the lock: a job another worker already retried and took is no
    longer stalled, so it is never put back while it runs."""
    async with await psycopg.AsyncConnection.connect(libpq_url(url), autocommit=True) as c:
        got = await (
            await c.execute("SELECT pg_try_advisory_lock(%s)", (RECOVERY_LOCK,))
        ).fetchone()
        if not got[0]:
            return 0
        try:
            jobs = await app.job_manager.get_stalled_jobs(seconds_since_heartbeat=stalled_after_s)
            n = 0
            for job in jobs:
                log.warning("job %s (%s) lost its worker; retrying", job.id, job.task_name)
                await app.job_manager.retry_job(job)
                n += 1
            return n
        finally:
            await c.execute("SELECT pg_advisory_unlock(%s)", (RECOVERY_LOCK,))


async def run_worker(rt, install_signal_handlers: bool = True) -> None:
    """Run a worker until cancelled (or SIGINT/SIGTERM when it owns the signals)."""
    st = rt.settings
    app = make_app(rt.db.url, sync=False)
    async with app.open_async():

        async def recovery_loop() -> None:
            while True:
                try:
                    await recover_stalled(app, rt.db.url, st.stalled_after_s)
                except Exception as exc:  # the database blinked: try again next round
                    log.warning("stalled-job recovery failed: %s", exc)
                await asyncio.sleep(max(1.0, st.heartbeat_s))

        loop_task = asyncio.create_task(recovery_loop())
        try:
            await app.run_worker_async(
                queues=[QUEUE, MAP_QUEUE],
                concurrency=st.worker_concurrency,
                update_heartbeat_interval=st.heartbeat_s,
                stalled_worker_timeout=st.stalled_after_s,
                additional_context={"runtime": rt},
                install_signal_handlers=install_signal_handlers,
            )
        finally:
            loop_task.cancel()
