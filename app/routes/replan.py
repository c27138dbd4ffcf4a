"""Telemetry and MPC replans: a vessel reports the state after a step; the remaining durations
are re-optimized from it (no LLM call) and accepted only under the trust-region guard."""

from __future__ import annotations

import math
import threading
import time
from datetime import UTC, datetime, timedelta

import torch
from fastapi import APIRouter, Request
from sqlalchemy import select

from app.auth import AS_VESSEL, Principal
from app.db import Plan, Telemetry, utcnow
from app.metrics import REPLAN_DECISIONS, REPLAN_LATENCY
from app.problems import ERRORS, Problem
from app.schemas import body_hash
from app.telemetry_schemas import ReplanOut, ReplanRequest
from services.domain import Mission
from services.planning.replan import replan
from services.planning.state_bounds import implausible

router = APIRouter(prefix="/v1", responses=ERRORS)
# One replan computes at a time per process: the rollout is per-op-overhead bound and holds the
# GIL, so two at once on this CPU finish later than two in a row (measured: 0.97 vs 2.4 req/s).
_COMPUTE = threading.Lock()
CLOCK_SKEW = timedelta(minutes=5)  # a vessel's clock may be this far from ours
GOAL_REACHED_M = 0.5  # a report this close to the goal ends the mission (half the
# benchmarks' 1 m success radius: closer than any remaining step would be expected to bring it)


def _replayed(t: Telemetry, h: str) -> ReplanOut:
    if t.request_hash != h:
        raise Problem(409, "Conflict", f"seq {t.seq} was already used by a different report")
    return ReplanOut(**{**t.decision, "replayed": True})


@router.post("/plans/{plan_id}/replan", response_model=ReplanOut)
def post_replan(
    request: Request, plan_id: str, req: ReplanRequest, who: Principal = AS_VESSEL
) -> ReplanOut:
    """Store the telemetry and answer the guard's decision with the remaining steps.

    Runs in the server's thread pool (off the event loop). A repeated ``(plan, seq)`` replays the
    stored answer; a ``seq`` older than the last applied one is 409."""
    t0 = time.perf_counter()
    rt = request.app.state.rt
    h = body_hash(req)
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id) if len(plan_id) <= 64 else None
        if plan is None or plan.vehicle_id != who.vehicle_id:
            raise Problem(404, "Not Found", f"no plan {plan_id!r} for vehicle {who.vehicle_id!r}")
        old = s.scalar(
            select(Telemetry).where(Telemetry.plan_id == plan_id, Telemetry.seq == req.seq)
        )
        if old is not None:
            return _replayed(old, h)
        if plan.status != "succeeded" or plan.execution is None:
            raise Problem(409, "Conflict", f"plan is {plan.status}; replans need a finished plan")
        ex = dict(plan.execution)
        mission = Mission.model_validate(plan.mission)
        created_at = plan.created_at
    vehicle = rt.model(mission.platform).vehicle
    _check(req, ex, mission, vehicle.state_names, created_at)
    macros, durations = ex["macros"], list(ex["durations"])
    rest_m, rest_d = macros[req.step_index + 1 :], durations[req.step_index + 1 :]
    pos = [req.state[i] for i in vehicle.pos_idx]
    d_goal = math.dist(pos[: mission.dim], mission.goal)
    if rest_m and d_goal <= GOAL_REACHED_M:
        out = dict(
            accepted=True,
            reason=f"goal reached: {d_goal:.2f} m from the goal (within "
            f"{GOAL_REACHED_M} m); the remaining steps are skipped",
            threshold=0.0,
            warm_total_s=float(sum(rest_d)),
            new_total_s=0.0,
            proposed_durations=[0.0] * len(rest_m),
            predicted_d_goal_m=d_goal,
        )
        new_rest = [0.0] * len(rest_m)
    elif rest_m:
        model = rt.model(mission.platform)
        with _COMPUTE:
            dec = replan(
                model,
                mission,
                rest_m,
                rest_d,
                torch.tensor(req.state, dtype=model.feat_mean.dtype),
                wave_hs=req.wave_hs,
                compiled=rt.compiled(mission.platform),
            )
        out = dict(
            accepted=dec.accepted,
            reason=dec.reason,
            threshold=dec.threshold,
            warm_total_s=dec.warm_total_s,
            new_total_s=dec.new_total_s,
            proposed_durations=[round(d, 3) for d in dec.proposed],
            predicted_d_goal_m=_finite_or_none(dec.predicted_d_goal_m),
        )
        new_rest = [round(d, 3) for d in dec.durations]
    else:
        out = dict(
            accepted=True,
            reason="last step executed: nothing left to replan",
            threshold=0.0,
            warm_total_s=0.0,
            new_total_s=0.0,
            proposed_durations=[],
            predicted_d_goal_m=None,
        )
        new_rest = []
    decision = ReplanOut(
        plan_id=plan_id,
        seq=req.seq,
        step_index=req.step_index,
        goal_reached=d_goal <= GOAL_REACHED_M,
        measured_d_goal_m=d_goal,
        remaining_steps=[
            {"macro": m, "duration": d} for m, d in zip(rest_m, new_rest, strict=True)
        ],
        **out,
    )
    with rt.db.session() as s:  # apply, unless a concurrent report got there first
        plan = s.get(Plan, plan_id, with_for_update=True)
        old = s.scalar(
            select(Telemetry).where(Telemetry.plan_id == plan_id, Telemetry.seq == req.seq)
        )
        if old is not None:
            return _replayed(old, h)
        cur = plan.execution
        if cur["last_seq"] is not None and req.seq < cur["last_seq"]:
            raise Problem(
                409,
                "Conflict",
                f"seq {req.seq} is older than the last applied report ({cur['last_seq']})",
            )
        plan.execution = {
            **cur,
            "durations": durations[: req.step_index + 1] + new_rest,
            "executed_index": req.step_index,
            "last_seq": req.seq,
            "last_measured_at": req.timestamp.isoformat(),
            "done": not rest_m or decision.goal_reached,
        }
        plan.touch()
        s.add(
            Telemetry(
                plan_id=plan_id,
                seq=req.seq,
                step_index=req.step_index,
                state=req.state,
                measured_at=req.timestamp,
                wave_hs=req.wave_hs,
                request_hash=h,
                decision=decision.model_dump(mode="json"),
            )
        )
    REPLAN_DECISIONS.labels("accepted" if decision.accepted else "rejected").inc()
    REPLAN_LATENCY.observe(time.perf_counter() - t0)
    return decision


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _invalid(field: str, message: str) -> Problem:
    return Problem(
        422, "Invalid request", f"{field}: {message}", errors=[{"field": field, "message": message}]
    )


def _check(
    req: ReplanRequest, ex: dict, mission: Mission, names: tuple[str, ...], created_at: datetime
) -> None:
    """Refuse a report that cannot be this vessel's latest truth; the plan stays untouched."""
    n = len(ex["macros"])
    if req.step_index >= n:
        raise _invalid("step_index", f"{req.step_index} but the plan has {n} steps (0-based)")
    if ex["last_seq"] is not None and req.seq < ex["last_seq"]:
        raise Problem(
            409,
            "Conflict",
            f"seq {req.seq} is older than the last applied report ({ex['last_seq']})",
        )
    if req.step_index < ex.get("executed_index", -1):
        raise Problem(
            409,
            "Conflict",
            f"step_index {req.step_index} is before step "
            f"{ex['executed_index']}, already reported executed",
        )
    if len(req.state) != len(names):
        raise _invalid(
            "state",
            f"{mission.platform} state has {len(names)} values (see GET "
            f"/v1/platforms state_names), got {len(req.state)}",
        )
    errors = implausible(names, req.state)
    if errors:
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors[:5])
        raise Problem(422, "Invalid request", detail, errors=errors)
    ts = req.timestamp if req.timestamp.tzinfo else req.timestamp.replace(tzinfo=UTC)
    if ts < created_at - CLOCK_SKEW:
        raise _invalid(
            "timestamp",
            f"{ts.isoformat()} is before the plan was created ({created_at.isoformat()})",
        )
    if ts > utcnow() + CLOCK_SKEW:
        raise _invalid(
            "timestamp",
            f"{ts.isoformat()} is in the future (clocks more than {CLOCK_SKEW.seconds} s apart?)",
        )
    last = ex.get("last_measured_at")
    if last is not None and ts < datetime.fromisoformat(last):
        raise _invalid("timestamp", f"{ts.isoformat()} is older than the last report ({last})")
