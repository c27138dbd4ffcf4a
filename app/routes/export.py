"""A plan for ground control stations: ``GET /v1/plans/{id}/export/{format}``."""

from __future__ import annotations

import json
import re
from typing import Literal

from fastapi import APIRouter, Request, Response
from sqlalchemy import select

from app.auth import AS_READER, Principal
from app.db import Plan, Telemetry
from app.problems import ERRORS, Problem
from services.domain import Mission
from services.export.features import feature_collection
from services.export.qgc import qgc_plan, waypoints_text

router = APIRouter(prefix="/v1", responses=ERRORS)
ExportFormat = Literal["qgc-plan", "waypoints", "geojson"]
MEDIA = {
    "qgc-plan": ("application/json", "plan"),
    "waypoints": ("text/plain; charset=utf-8", "waypoints"),
    "geojson": ("application/geo+json", "geojson"),
}


def _filename(name: str, ext: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "mission"
    return f"{stem[:60]}.{ext}"


@router.get(
    "/plans/{plan_id}/export/{fmt}",
    response_class=Response,
    responses={200: {"content": {m: {} for m, _ in MEDIA.values()}}},
)
def export_plan(
    request: Request, plan_id: str, fmt: ExportFormat, who: Principal = AS_READER
) -> Response:
    """The plan as a QGroundControl ``.plan`` (``qgc-plan``), a ``QGC WPL 110`` file
    (``waypoints``: Mission Planner, MAVProxy) or a GeoJSON FeatureCollection (``geojson``:
    Cockpit's map overlay; with the executed track). Needs a finished plan of a mission with
    an ``origin``."""
    with request.app.state.rt.db.session() as s:
        plan = s.get(Plan, plan_id) if len(plan_id) <= 64 else None
        if plan is None or not who.may_see_vehicle(plan.vehicle_id):
            raise Problem(404, "Not Found", f"no plan {plan_id!r}")
        if plan.status != "succeeded":
            raise Problem(409, "Conflict", f"plan is {plan.status}; exports need a finished plan")
        mission = Mission.model_validate(plan.mission)
        path = (plan.result or {}).get("predicted_path") or []
        states = s.scalars(
            select(Telemetry.state).where(Telemetry.plan_id == plan_id).order_by(Telemetry.seq)
        ).all()
    if mission.origin is None:
        raise Problem(
            409,
            "Conflict",
            "the mission has no origin: post it with origin {lat, lon} to export it",
        )
    media, ext = MEDIA[fmt]
    if fmt == "qgc-plan":
        body = json.dumps(qgc_plan(mission, path), indent=2)
    elif fmt == "waypoints":
        body = waypoints_text(mission, path)
    else:
        start = mission.start[: mission.dim]
        track = [start] + [st[: mission.dim] for st in states]  # position leads both states
        body = json.dumps(feature_collection(mission, path, track if states else [], mission.name))
    return Response(
        body,
        media_type=media,
        headers={"Content-Disposition": f'attachment; filename="{_filename(mission.name, ext)}"'},
    )
