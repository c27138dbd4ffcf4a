"""What a plan is flown against and what the vessel reported: the stored mission, and the
executed track with each replan decision (what a map of the plan draws)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from pydantic import BaseModel, Field
from sqlalchemy import select

from app.auth import AS_READER, Principal
from app.db import Telemetry
from app.problems import ERRORS
from app.routes.plans import cached_json, get_plan_record
from models.dynamics import make_vehicle
from services.geo import LocalFrame

router = APIRouter(prefix="/v1", responses=ERRORS)
MAX_REPORTS = 1000  # per page; a 2 s reporting vessel sends 1,800 an hour


class ReportOut(BaseModel):
    seq: int
    step_index: int
    elapsed_s: float | None = Field(None, description="into the step; None: at its end")
    measured_at: str
    position: list[float] = Field(description="north, east (, down) m in the mission frame")
    position_wgs84: list[float] | None = Field(None, description="lat, lon, when an origin")
    heading_rad: float
    accepted: bool = Field(description="the guard's decision on the proposed rest")
    reason: str
    threshold: float
    warm_total_s: float
    new_total_s: float
    goal_reached: bool
    measured_d_goal_m: float


class TrackOut(BaseModel):
    plan_id: str
    reports: list[ReportOut] = Field(description="oldest first")
    last_seq: int | None = Field(None, description="pass as after_seq for the newer ones")


@router.get("/plans/{plan_id}/mission", responses={304: {"description": "unchanged"}})
def get_mission(request: Request, plan_id: str, who: Principal = AS_READER):
    """The mission as the planner read it: start, goal, boxes (NED m about ``origin``),
    environment; with an origin also ``wgs84``: the start, goal and each box's horizontal
    corners as [lat, lon] (what a map on a real basemap draws)."""
    mission = dict(get_plan_record(request, plan_id, who).mission)
    if mission.get("origin"):
        mission["wgs84"] = mission_wgs84(mission)
    return cached_json(request, mission)


def mission_wgs84(mission: dict) -> dict:
    """``start``, ``goal`` [lat, lon] and ``boxes``: each box's four horizontal corners."""
    o = mission["origin"]
    frame = LocalFrame(o["lat"], o["lon"])

    def ll(n: float, e: float) -> list[float]:
        return [round(v, 8) for v in frame.to_latlon(n, e)]

    boxes = []
    for b in mission["boxes"]:
        (n, e), (hn, he) = b["center"][:2], b["half"][:2]
        corners = ((n - hn, e - he), (n - hn, e + he), (n + hn, e + he), (n + hn, e - he))
        boxes.append([ll(*c) for c in corners])
    start, goal = mission["start"], mission["goal"]
    return {"start": ll(start[0], start[1]), "goal": ll(goal[0], goal[1]), "boxes": boxes}


@router.get(
    "/plans/{plan_id}/telemetry",
    response_model=TrackOut,
    responses={304: {"description": "unchanged"}},
)
def get_telemetry(
    request: Request,
    plan_id: str,
    who: Principal = AS_READER,
    after_seq: int = Query(-1, ge=-1, le=2**31 - 1, description="only the reports after this seq"),
):
    """The vessel's reports, oldest first (at most 1,000 per page), each with the position and
    heading replanned from and the replan decision it got."""
    plan = get_plan_record(request, plan_id, who)
    origin = plan.mission.get("origin")
    frame = LocalFrame(origin["lat"], origin["lon"]) if origin else None
    veh = make_vehicle(plan.platform)
    q = (
        select(Telemetry)
        .where(Telemetry.plan_id == plan_id, Telemetry.seq > after_seq)
        .order_by(Telemetry.seq)
        .limit(MAX_REPORTS)
    )
    with request.app.state.rt.db.session() as s:
        rows = list(s.scalars(q))
    reports = []
    for t in rows:
        d = t.decision
        pos = [round(t.state[i], 3) for i in veh.pos_idx]
        reports.append(
            ReportOut(
                seq=t.seq,
                step_index=t.step_index,
                elapsed_s=d.get("elapsed_s"),
                measured_at=t.measured_at.isoformat(),
                position=pos,
                position_wgs84=(
                    [round(v, 8) for v in frame.to_latlon(pos[0], pos[1])] if frame else None
                ),
                heading_rad=round(t.state[veh.yaw_idx], 4),
                accepted=d["accepted"],
                reason=d["reason"],
                threshold=d["threshold"],
                warm_total_s=d["warm_total_s"],
                new_total_s=d["new_total_s"],
                goal_reached=d["goal_reached"],
                measured_d_goal_m=d["measured_d_goal_m"],
            )
        )
    last = rows[-1].seq if rows else None
    return cached_json(request, TrackOut(plan_id=plan_id, reports=reports, last_seq=last))
