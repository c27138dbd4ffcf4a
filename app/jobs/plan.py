"""The plan job body: stored plan row in, optimized plan (or a failure with a reason) out."""

from __future__ import annotations

import logging
import os
import socket
import time
from dataclasses import replace

from pydantic import ValidationError
from sqlalchemy.exc import OperationalError

from app.db import TERMINAL, Plan, utcnow
from app.metrics import LLM_FALLBACKS, PLAN_LATENCY, PLANS_FINISHED
from app.runtime import Runtime
from services.domain import Mission
from services.geo import LocalFrame
from services.planning import optimizer
from services.planning.llm_skeleton import llm_skeleton_within
from services.planning.optimizer import OptimizerParams
from services.planning.planner import LLMOutcome, plan_mission

log = logging.getLogger("wmplan.jobs")
WORKER = f"{socket.gethostname()}:{os.getpid()}"  # shown in a running plan's progress


class PlanCancelled(Exception):  # noqa: N818
    pass


def _update(rt: Runtime, plan_id: str, **fields) -> Plan | None:
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id, with_for_update=True)
        if plan is None:
            return None
        for k, v in fields.items():
            setattr(plan, k, v)
        plan.touch()
        return plan


def _status(rt: Runtime, plan_id: str) -> str | None:
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id)
        return plan.status if plan else None


def budget_params(budget: dict) -> OptimizerParams | None:
    """The optimizer's tunables under a mission's ``options.budget`` caps (``cd_rounds``,
    ``adam_iters``); None without caps (the optimizer's defaults)."""
    caps = {"max_cd_rounds": budget.get("cd_rounds"), "adam_iters": budget.get("adam_iters")}
    caps = {k: v for k, v in caps.items() if v is not None}
    return replace(optimizer.DEFAULT, **caps) if caps else None


def run_plan(rt: Runtime, plan_id: str, attempt: int = 0, max_attempts: int = 1) -> None:
    """Plan ``plan_id``. Safe to run again for the same plan (retries, stalled workers)."""
    t0 = time.perf_counter()
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id, with_for_update=True)
        if plan is None:
            log.warning("plan %s vanished; nothing to do", plan_id)
            return
        if plan.status in TERMINAL:
            log.info("plan %s already %s; nothing to do", plan_id, plan.status)
            return
        plan.status = "running"
        plan.attempts += 1
        plan.started_at = plan.started_at or utcnow()
        plan.progress = {
            "phase": "skeleton",
            "best_J": None,
            "attempt": plan.attempts,
            "worker": WORKER,
        }
        plan.touch()
        mission_doc, options, stored_llm = plan.mission, plan.options, plan.llm
        planner = plan.planner

    def check_cancelled() -> None:
        if _status(rt, plan_id) == "cancelled":
            raise PlanCancelled

    try:
        mission = Mission.model_validate(mission_doc)
        if stored_llm is not None:
            llm = LLMOutcome.from_json(stored_llm)
        elif options.get("use_llm", True):
            # the one LLM call of this mission, bounded by the plan's deadline
            client, deadline = rt.llm_client()
            llm = llm_skeleton_within(
                mission,
                client,
                deadline,
                rt.llm_breaker,
                poll=check_cancelled,
            )
            _update(rt, plan_id, llm=llm.to_json())  # committed before any optimization
        else:
            llm = LLMOutcome("not_configured", None, {"reason": "use_llm is false"})
            _update(rt, plan_id, llm=llm.to_json())
        if stored_llm is None and llm.status != "ok":
            LLM_FALLBACKS.labels(llm.status).inc()

        def progress(phase: str, best: float) -> None:
            check_cancelled()
            _update(
                rt,
                plan_id,
                progress={"phase": phase, "best_J": best, "attempt": attempt + 1, "worker": WORKER},
            )

        budget = options.get("budget") or {}
        compiled = rt.compiled(mission.platform)  # False while the warm-up still compiles
        rollouts = rt.rollouts(mission.platform)  # compiled, kernel or eager: said in the plan
        res = plan_mission(
            mission,
            planner,
            rt.model(mission.platform),
            llm=llm,
            compiled=compiled,
            progress=progress,
            params=budget_params(budget),
        )
    except PlanCancelled:
        log.info("plan %s cancelled while running", plan_id)
        return
    except (OperationalError, OSError) as exc:
        if attempt + 1 < max_attempts:
            _safe_progress(rt, plan_id, f"retrying after a transient error: {exc}")
            raise
        _fail(rt, plan_id, f"transient error, retries exhausted: {exc}")
        raise
    except (ValidationError, ValueError) as exc:
        _fail(rt, plan_id, f"cannot plan this mission: {exc}")
        return
    except Exception as exc:
        _fail(rt, plan_id, f"internal error: {type(exc).__name__}: {exc}")
        raise
    doc = res.as_dict()
    llm_wait = 0.0 if stored_llm is not None else llm.detail.get("wait_s", 0.0)
    doc["timings"] = {
        "llm_wait_s": llm_wait,
        "optimize_s": round(res.plan_time_s, 3),
        "rollout_s": round(res.rollout_s, 3),  # of optimize_s, in the world model's rollouts
        "total_s": round(time.perf_counter() - t0, 3),
        "compiled": compiled,
        "rollouts": rollouts,
    }
    doc["plan_time_s"] = doc["timings"]["total_s"]  # what the client waited, the LLM included
    if options.get("map_id"):
        doc["map_check"] = _map_check(rt, options["map_id"], res.predicted_path)
    if mission.origin is not None:
        frame = LocalFrame(mission.origin.lat, mission.origin.lon)
        doc["predicted_path_wgs84"] = frame.path_latlon(res.predicted_path)
    steps = doc["steps"]
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id, with_for_update=True)
        if plan is None or plan.status == "cancelled":
            return
        plan.result = {**doc, "predicted_path": res.predicted_path}
        plan.execution = {
            "macros": [st["macro"] for st in steps],
            "durations": [st["duration"] for st in steps],
            "executed_index": -1,
            "last_seq": None,
        }
        plan.status = "succeeded"
        plan.progress = {"phase": "done", "best_J": res.J, "attempt": attempt + 1}
        plan.finished_at = utcnow()
        plan.touch()
    PLAN_LATENCY.labels(mission.platform).observe(time.perf_counter() - t0)
    PLANS_FINISHED.labels("succeeded").inc()


def _map_check(rt: Runtime, map_id: str, path: list[list[float]]) -> dict:
    """Does the predicted path stay on the map's classified cells? (The corridor covers the
    candidate routes; the optimizer may wander off them, where obstacles are unknown.)"""
    from app.db import MapRecord
    from services.mapping.pipeline import unmapped_points
    from services.mapping.raster import Georef

    with rt.db.session() as s:
        m = s.get(MapRecord, map_id)
        georef, grid = Georef(**m.request["georef"]), (m.result or {}).get("grid")
    if grid is None:
        return {"map_id": map_id, "status": "unknown"}
    n = unmapped_points(georef, grid, path)
    out = {"map_id": map_id, "unmapped_points": n, "status": "ok" if n == 0 else "warning"}
    if n:
        out["warning"] = (
            f"{n} predicted 1 Hz positions cross cells the map never classified "
            "(obstacles there are unknown); ingest the map without start/goal "
            "to classify all of it"
        )
    return out


def _safe_progress(rt: Runtime, plan_id: str, note: str) -> None:
    try:
        _update(rt, plan_id, progress={"phase": "retrying", "note": note})
    except Exception:  # the database itself may be what failed
        log.exception("could not record the retry of plan %s", plan_id)


def _fail(rt: Runtime, plan_id: str, reason: str) -> None:
    log.error("plan %s failed: %s", plan_id, reason)
    try:
        with rt.db.session() as s:
            plan = s.get(Plan, plan_id, with_for_update=True)
            if plan is not None and plan.status not in TERMINAL:
                plan.status, plan.error, plan.finished_at = "failed", reason, utcnow()
                plan.touch()
        PLANS_FINISHED.labels("failed").inc()
    except Exception:
        log.exception("could not mark plan %s failed", plan_id)
