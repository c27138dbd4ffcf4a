"""Missions and plans: create (idempotent), read, list (cursor + ETag), events, cancel."""

from __future__ import annotations

import asyncio
import base64
import hashlib
import json
from datetime import datetime, timedelta

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse, StreamingResponse
from sqlalchemy import and_, delete, or_, select
from sqlalchemy.exc import IntegrityError

from app.auth import AS_OPERATOR, AS_READER, Principal
from app.db import TERMINAL, IdempotencyRecord, MapRecord, Plan, utcnow
from app.jobs.queue import defer_plan
from app.problems import ERRORS, Problem
from app.schemas import VEHICLE_ID, MissionRequest, PlanOut, PlanPage, body_hash
from services.export import EXPORT_FORMATS

router = APIRouter(prefix="/v1", responses=ERRORS)
READERS = ("operator", "viewer", "vessel")
IDEMPOTENCY_HEADER = Header(None, alias="Idempotency-Key", max_length=200)
STATUS_PATTERN = "^(queued|running|succeeded|failed|cancelled)$"
IDEMPOTENCY_STALE = timedelta(minutes=2)  # an in-flight key older than this was abandoned


def plan_out(p: Plan) -> PlanOut:
    res = p.result or {}
    steps = None
    if p.execution:
        ex = p.execution
        steps = [
            {"macro": m, "duration": d} for m, d in zip(ex["macros"], ex["durations"], strict=True)
        ]
    return PlanOut(
        id=p.id,
        status=p.status,
        platform=p.platform,
        vehicle_id=p.vehicle_id,
        planner=p.planner,
        name=p.mission.get("name", "mission"),
        progress=p.progress or {},
        steps=steps,
        predicted=res.get("predicted"),
        predicted_path=res.get("predicted_path"),
        predicted_path_wgs84=res.get("predicted_path_wgs84"),
        origin=p.mission.get("origin"),
        safety=res.get("safety"),
        candidates=res.get("candidates"),
        phases=res.get("phases"),
        map_check=res.get("map_check"),
        llm=p.llm and {"status": p.llm["status"], **p.llm.get("detail", {})},
        error=p.error,
        attempts=p.attempts,
        version=p.version,
        created_at=p.created_at,
        started_at=p.started_at,
        finished_at=p.finished_at,
        plan_time_s=res.get("plan_time_s"),
        timings=res.get("timings"),
        links={
            "self": f"/v1/plans/{p.id}",
            "events": f"/v1/plans/{p.id}/events",
            "replan": f"/v1/plans/{p.id}/replan",
            "cancel": f"/v1/plans/{p.id}/cancel",
            **(
                {f"export_{f}": f"/v1/plans/{p.id}/export/{f}" for f in EXPORT_FORMATS}
                if p.mission.get("origin")
                else {}
            ),
        },
    )


def _etag(doc) -> str:
    raw = json.dumps(jsonable_encoder(doc), sort_keys=True, separators=(",", ":")).encode()
    return 'W/"' + hashlib.sha256(raw).hexdigest()[:20] + '"'


def cached_json(request: Request, doc, status: int = 200) -> Response:
    """JSON with an ETag; ``304`` when ``If-None-Match`` already has it."""
    tag = _etag(doc)
    inm = request.headers.get("if-none-match", "")
    # RFC 9110 section 13.1.2: If-None-Match uses the weak comparison (W/ is ignored)
    presented = {t.strip().removeprefix("W/") for t in inm.split(",")}
    if tag.removeprefix("W/") in presented or inm.strip() == "*":
        return Response(status_code=304, headers={"ETag": tag})
    return JSONResponse(jsonable_encoder(doc), status_code=status, headers={"ETag": tag})


def _create(request: Request, req: MissionRequest, who: Principal, key: str | None) -> Response:
    rt = request.app.state.rt
    h = body_hash(req)
    if key is not None:
        if not 1 <= len(key) <= 200:
            raise Problem(422, "Invalid request", "Idempotency-Key must be 1-200 characters")
        with rt.db.session() as s:  # claim the key (its own transaction, visible to others)
            rec = s.scalar(
                select(IdempotencyRecord).where(
                    IdempotencyRecord.principal == who.id, IdempotencyRecord.key == key
                )
            )
            if rec is None:
                s.add(IdempotencyRecord(principal=who.id, key=key, request_hash=h))
                try:
                    s.flush()
                except IntegrityError:
                    raise Problem(
                        409, "Conflict", "a request with this Idempotency-Key is in flight"
                    ) from None
            else:
                if rec.request_hash != h:
                    raise Problem(
                        422,
                        "Idempotency-Key reused",
                        "this Idempotency-Key was used with a different body",
                    )
                if rec.state == "done":
                    return JSONResponse(
                        rec.response,
                        status_code=rec.status_code or 202,
                        headers={"Location": rec.location or "", "Idempotent-Replayed": "true"},
                    )
                if utcnow() - rec.created_at < IDEMPOTENCY_STALE:
                    raise Problem(
                        409, "Conflict", "a request with this Idempotency-Key is in flight"
                    )
                rec.created_at = utcnow()  # abandoned by a crashed request: take it over
    try:
        return _create_plan(rt, request, req, who, key)
    except BaseException:
        if key is not None:  # release the claim: a retry of this request may go ahead
            with rt.db.session() as s:
                s.execute(
                    delete(IdempotencyRecord).where(
                        IdempotencyRecord.principal == who.id,
                        IdempotencyRecord.key == key,
                        IdempotencyRecord.state == "in_flight",
                    )
                )
        raise


def _mission_for(rt, req: MissionRequest):
    """The domain mission; with ``map_id``, on that map's boxes (422/409 when it cannot be)."""
    if req.map_id is None:
        return req.mission()
    from app.db import MapRecord

    with rt.db.session() as s:
        m = s.get(MapRecord, req.map_id)
        status, result, error = (m.status, m.result, m.error) if m else (None, None, None)
    if status is None:
        raise Problem(
            422,
            "Invalid request",
            f"map_id: no map {req.map_id!r}",
            errors=[{"field": "map_id", "message": "no such map"}],
        )
    if status in ("queued", "running"):
        raise Problem(
            409,
            "Conflict",
            f"map {req.map_id} is still {status}; post the mission "
            "when GET /v1/maps/{id} says succeeded",
        )
    if status != "succeeded":
        raise Problem(
            422,
            "Invalid request",
            f"map_id: map {req.map_id} {status}: {error}",
            errors=[{"field": "map_id", "message": f"map {status}"}],
        )
    try:
        return req.with_map(result)
    except ValueError as exc:
        raise Problem(
            422,
            "Invalid request",
            f"mission on map {req.map_id}: {exc}",
            errors=[{"field": "map_id", "message": str(exc)}],
        ) from None


def _create_plan(
    rt, request: Request, req: MissionRequest, who: Principal, key: str | None
) -> Response:
    mission = _mission_for(rt, req)
    with rt.db.session() as s:  # plan row + its job: one transaction
        options = {**req.options.model_dump(), "map_id": req.map_id}
        plan = Plan(
            platform=req.platform,
            vehicle_id=req.vehicle_id,
            planner=req.planner,
            mission=mission.model_dump(),
            options=options,
            progress={"phase": "queued"},
            attempts=0,
            version=1,
            created_by=who.id,
        )
        s.add(plan)
        s.flush()
        plan.job_id = defer_plan(request.app.state.queue, s, plan.id)
        body = jsonable_encoder(plan_out(plan))
        location = f"/v1/plans/{plan.id}"
        if key is not None:
            rec = s.scalar(
                select(IdempotencyRecord).where(
                    IdempotencyRecord.principal == who.id, IdempotencyRecord.key == key
                )
            )
            rec.state, rec.status_code, rec.response, rec.location = "done", 202, body, location
    return JSONResponse(body, status_code=202, headers={"Location": location})


@router.post(
    "/missions",
    status_code=202,
    response_model=PlanOut,
    summary="Post a mission; planning runs in a worker",
    responses={202: {"description": "accepted; poll Location"}},
)
def create_mission(
    request: Request,
    req: MissionRequest,
    who: Principal = AS_OPERATOR,
    idempotency_key: str | None = IDEMPOTENCY_HEADER,
):
    """Queue a plan for the mission. With ``Idempotency-Key``, the same key and body replay the
    first answer, the same key with another body is 422, and a key still in flight is 409."""
    return _create(request, req, who, idempotency_key)


def get_plan_record(request: Request, plan_id: str, who: Principal) -> Plan:
    """The stored plan, if ``who`` may see it; else 404 (a vessel sees its own vehicle's)."""
    with request.app.state.rt.db.session() as s:
        plan = s.get(Plan, plan_id) if len(plan_id) <= 64 else None
        if plan is None or not who.may_see_vehicle(plan.vehicle_id):
            raise Problem(404, "Not Found", f"no plan {plan_id!r}")
        return plan


@router.get(
    "/plans/{plan_id}",
    response_model=PlanOut,
    responses={304: {"description": "unchanged (If-None-Match)"}},
)
def get_plan(request: Request, plan_id: str, who: Principal = AS_READER):
    """Status, progress (phase, best J so far), steps, predicted metrics, LLM info, timings."""
    return cached_json(request, plan_out(get_plan_record(request, plan_id, who)))


def encode_cursor(p: Plan | MapRecord) -> str:
    """An opaque cursor after row ``p`` of a newest-first listing (created_at, id)."""
    raw = json.dumps([p.created_at.isoformat(), p.id]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(c: str) -> tuple[datetime, str]:
    try:
        ts, pid = json.loads(base64.urlsafe_b64decode(c + "=" * (-len(c) % 4)))
        return datetime.fromisoformat(ts), str(pid)
    except Exception:
        raise Problem(422, "Invalid request", "cursor: not a cursor from this API") from None


@router.get(
    "/plans", response_model=PlanPage, responses={304: {"description": "unchanged (If-None-Match)"}}
)
def list_plans(
    request: Request,
    who: Principal = AS_READER,
    status: str | None = Query(None, pattern=STATUS_PATTERN),
    platform: str | None = Query(None, pattern="^(auv|asv)$"),
    vehicle: str | None = Query(None, pattern=VEHICLE_ID),
    limit: int = Query(20, ge=1, le=100),
    cursor: str | None = Query(None, max_length=400),
):
    """Newest first; pass ``next_cursor`` back as ``cursor`` for the next page."""
    q = select(Plan).order_by(Plan.created_at.desc(), Plan.id.desc()).limit(limit + 1)
    if status:
        q = q.where(Plan.status == status)
    if platform:
        q = q.where(Plan.platform == platform)
    if vehicle:
        q = q.where(Plan.vehicle_id == vehicle)
    if who.role == "vessel":
        q = q.where(Plan.vehicle_id == who.vehicle_id)
    if cursor:
        ts, pid = decode_cursor(cursor)
        q = q.where(or_(Plan.created_at < ts, and_(Plan.created_at == ts, Plan.id < pid)))
    with request.app.state.rt.db.session() as s:
        rows = list(s.scalars(q))
    nxt = encode_cursor(rows[limit - 1]) if len(rows) > limit else None
    page = PlanPage(items=[plan_out(p) for p in rows[:limit]], next_cursor=nxt)
    return cached_json(request, page)


@router.post("/plans/{plan_id}/cancel", response_model=PlanOut)
def cancel_plan(request: Request, plan_id: str, who: Principal = AS_OPERATOR):
    """Cancel a queued or running plan (a running job stops at its next phase)."""
    rt = request.app.state.rt
    with rt.db.session() as s:
        plan = s.get(Plan, plan_id, with_for_update=True) if len(plan_id) <= 64 else None
        if plan is None:
            raise Problem(404, "Not Found", f"no plan {plan_id!r}")
        if plan.status in TERMINAL:
            raise Problem(409, "Conflict", f"plan is already {plan.status}")
        was_queued = plan.status == "queued"
        plan.status, plan.finished_at, plan.error = "cancelled", utcnow(), "cancelled by operator"
        plan.touch()
        job_id = plan.job_id
        out = plan_out(plan)
    if was_queued and job_id is not None:
        request.app.state.queue.job_manager.cancel_job_by_id(job_id, abort=False)
    return out


def _stream_done(plan: Plan, follow: bool) -> bool:
    """Ends a plan's event stream: a final status; with ``follow``, a succeeded plan only once
    its execution is over (last step reported, or goal reached)."""
    if plan.status in ("failed", "cancelled"):
        return True
    if plan.status != "succeeded":
        return False
    return not follow or bool((plan.execution or {}).get("done"))


def _last_event_id(request: Request) -> int:
    raw = request.headers.get("last-event-id", "")
    return int(raw) if raw.isdigit() and len(raw) < 12 else -1


FOLLOW = Query(
    False, description="go on after `succeeded`: an event per replan until the execution is over"
)


@router.get(
    "/plans/{plan_id}/events",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/event-stream": {}},
            "description": "a `plan` event per status/phase change",
        }
    },
)
async def plan_events(
    request: Request, plan_id: str, who: Principal = AS_READER, follow: bool = FOLLOW
):
    """Server-sent events: the plan document on every change (``id`` is its version), ending
    after a final status (with ``follow``, after the execution). A reconnecting client's
    ``Last-Event-ID`` resumes after that version."""
    await run_in_threadpool(get_plan_record, request, plan_id, who)  # 404 before streaming
    seen = _last_event_id(request)

    async def stream():
        nonlocal seen
        idle = 0.0
        while True:
            plan = await run_in_threadpool(get_plan_record, request, plan_id, who)
            if plan.version > seen:
                seen = plan.version
                doc = plan_out(plan).model_dump_json()
                yield f"event: plan\nid: {plan.version}\ndata: {doc}\n\n"
            if _stream_done(plan, follow):
                return
            if await request.is_disconnected():
                return
            await asyncio.sleep(0.25)
            idle += 0.25
            if idle >= 15:
                idle = 0.0
                yield ": keep-alive\n\n"

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )
