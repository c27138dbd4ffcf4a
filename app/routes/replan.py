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
from app.replan_batcher import ReplanBatcher
from app.schemas import body_hash
from app.telemetry_schemas import AdaptationOut, MeasurementIn, ReplanOut, ReplanRequest
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.geo import LocalFrame
from services.planning.adaptation import CurrentFit, adapted, update
from services.planning.planner import start_state
from services.planning.replan import ReplanProblem
from services.planning.state_bounds import implausible
from services.planning.state_estimate import (
    REPORTED,
    Measurement,
    estimate_state,
    executed_ticks,
)

router = APIRouter(prefix="/v1", responses=ERRORS)
# One rollout computes at a time per process: it is per-op-overhead bound and holds the GIL, so
# two at once on this CPU finish later than two in a row (measured: 0.97 vs 2.4 req/s). Replans
# that arrive together are solved together instead (app.replan_batcher).
_COMPUTE = threading.Lock()
_REPLANS = ReplanBatcher(lock=_COMPUTE)
OFF_PLAN_M = 100.0  # a report further than this from the planned path is refused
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
        path = (plan.result or {}).get("predicted_path") or []
        created_at = plan.created_at
    vehicle = rt.model(mission.platform).vehicle
    _check(req, ex, mission, vehicle.state_names, created_at)
    macros, durations = ex["macros"], list(ex["durations"])
    k = req.step_index
    mid = req.elapsed_s is not None and req.elapsed_s < durations[k] - 1e-6
    if mid and k <= ex.get("executed_index", -1):
        raise Problem(409, "Conflict", f"step {k} was already reported executed")
    elapsed = sum(durations[:k]) + (req.elapsed_s if mid else durations[k])
    ticks = executed_ticks(mission.platform, macros, durations, elapsed)
    state, sources = _state(req, mission, vehicle.state_names, ticks, path)
    errors = implausible(vehicle.state_names, state)
    if errors:
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors[:5])
        raise Problem(422, "Invalid request", detail, errors=errors)
    model = rt.model(mission.platform)
    compiled = rt.compiled(mission.platform)
    first = k if mid else k + 1  # the first step still (partly) to fly
    rest_m = macros[first:]
    rest_d = ([durations[k] - req.elapsed_s] if mid else []) + durations[k + 1 :]
    pos = [state[i] for i in vehicle.pos_idx]
    d_goal = math.dist(pos[: mission.dim], mission.goal)
    fit: CurrentFit | None = None
    if rest_m and d_goal > GOAL_REACHED_M:

        def prepare() -> ReplanProblem:  # in the batch's leader, under the compute lock
            nonlocal fit
            fit = _fit(ex.get("adaptation"), model, mission, ticks, state, compiled)
            x = torch.tensor(state, dtype=model.feat_mean.dtype)
            return ReplanProblem(adapted(mission, fit), rest_m, rest_d, x, req.wave_hs)

        dec = _REPLANS.submit(model, prepare, compiled)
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
    elif rest_m:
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
    if fit is None:  # no replan built it
        with _COMPUTE:
            fit = _fit(ex.get("adaptation"), model, mission, ticks, state, compiled)
    decision = ReplanOut(
        plan_id=plan_id,
        seq=req.seq,
        step_index=req.step_index,
        elapsed_s=req.elapsed_s,
        state=[round(v, 6) for v in state],
        state_sources=sources,
        goal_reached=d_goal <= GOAL_REACHED_M,
        measured_d_goal_m=d_goal,
        remaining_steps=[
            {"macro": m, "duration": d} for m, d in zip(rest_m, new_rest, strict=True)
        ],
        adaptation=_adaptation_out(mission, fit),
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
        if mid:  # the current step's new length: what it ran plus what is left of it
            new_rest = [round(req.elapsed_s + new_rest[0], 3), *new_rest[1:]]
        plan.execution = {
            **cur,
            "durations": durations[:first] + new_rest,
            "executed_index": first - 1,
            "last_seq": req.seq,
            "last_measured_at": req.timestamp.isoformat(),
            "done": not rest_m or decision.goal_reached,
            "adaptation": {**fit.as_dict(), "state": state, "elapsed_s": elapsed},
        }
        plan.touch()
        s.add(
            Telemetry(
                plan_id=plan_id,
                seq=req.seq,
                step_index=req.step_index,
                state=state,
                measurement=req.measurement and req.measurement.model_dump(exclude_none=True),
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
    if req.state is not None and len(req.state) != len(names):
        raise _invalid(
            "state",
            f"{mission.platform} state has {len(names)} values (see GET "
            f"/v1/platforms state_names), got {len(req.state)}",
        )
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


def _measurement(m: MeasurementIn, mission: Mission) -> Measurement:
    """The report in the mission's local frame, SI; 422 naming the field it cannot use."""
    if m.lat is not None:
        if mission.origin is None:
            raise _invalid("measurement.lat", "the mission has no origin: report north_m/east_m")
        pos = LocalFrame(mission.origin.lat, mission.origin.lon).to_ned(m.lat, m.lon)
    else:
        pos = (m.north_m, m.east_m)
    if mission.platform == "auv":
        if m.depth_m is None:
            raise _invalid("measurement.depth_m", "the AUV's report needs its depth")
        pos = (*pos, m.depth_m)
    heading = math.remainder(math.radians(m.heading_deg), 2 * math.pi)
    fraction = m.thrust_fraction()
    n_thrusters = 2 if mission.platform == "asv" else 8
    if fraction is not None and len(fraction) != n_thrusters:
        field = "thruster_fraction" if m.thruster_fraction is not None else "thruster_pwm_us"
        raise _invalid(
            f"measurement.{field}", f"the {mission.platform} has {n_thrusters} thrusters"
        )
    return Measurement(
        position=tuple(pos),
        heading=heading,
        velocity_ned=m.velocity_ned(),
        yaw_rate=m.yaw_rate_rad_s,
        roll=m.roll_rad,
        pitch=m.pitch_rad,
        roll_rate=m.roll_rate_rad_s,
        pitch_rate=m.pitch_rate_rad_s,
        thrust_fraction=fraction,
        soc=None if m.battery_remaining_pct is None else m.battery_remaining_pct / 100.0,
        vertical_measured=m.velocity_ned_m_s is not None and len(m.velocity_ned_m_s) == 3,
    )


def _fit(
    stored: dict | None,
    model: HybridSurrogate,
    mission: Mission,
    ticks: torch.Tensor,
    state: list[float],
    compiled: bool,
) -> CurrentFit:
    """The current fit after this report: the last one's (the prior at the first report, from
    the plan's start state) updated with the interval since (``services.planning.adaptation``).
    ``ticks``: every tick sent up to this report. Rolls out the model: the caller holds the
    compute lock (the replan batcher does, for the problems it builds)."""
    dtype = model.feat_mean.dtype
    if stored is None:
        fit, since = CurrentFit.prior(), 0
        x_prev = start_state(model, mission)
    else:
        fit, since = CurrentFit.from_dict(stored), round(stored["elapsed_s"] / model.dt)
        x_prev = torch.tensor(stored["state"], dtype=dtype)
    x_now = torch.tensor(state, dtype=dtype)
    return update(fit, model, mission, x_prev, ticks[since:], x_now, compiled=compiled)


def _adaptation_out(mission: Mission, fit: CurrentFit) -> AdaptationOut:
    cur = adapted(mission, fit).environment.current_ned
    return AdaptationOut(
        current_offset_ned_m_s=[round(v, 4) for v in fit.offset],
        planned_with=fit.significant(),
        current_ned_m_s=[round(v, 4) for v in cur],
        std_m_s=[round(v, 4) for v in fit.std_m_s()],
        intervals=fit.intervals,
        innovation_m=None if fit.innovation_m is None else [round(v, 3) for v in fit.innovation_m],
    )


def _state(
    req: ReplanRequest,
    mission: Mission,
    names: tuple[str, ...],
    ticks: torch.Tensor,
    path: list[list[float]],
) -> tuple[list[float], dict[str, str]]:
    """The model state to replan from, and where each value came from. ``ticks``: the plan's
    tick commands sent up to the report (``executed_ticks``)."""
    if req.state is not None:
        return list(req.state), dict.fromkeys(names, REPORTED)
    m = _measurement(req.measurement, mission)
    off = min((math.dist(p[:2], m.position[:2]) for p in path), default=0.0)
    if off > OFF_PLAN_M:
        field = "lat" if req.measurement.lat is not None else "north_m"
        raise _invalid(
            f"measurement.{field}",
            f"the position is {off:.0f} m from the planned path (more than {OFF_PLAN_M:.0f} m): "
            "not this plan's vessel, or a wrong frame",
        )
    yaw = 2 if mission.platform == "asv" else 5
    return estimate_state(mission.platform, mission.start[yaw], ticks, m)
