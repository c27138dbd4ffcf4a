"""A mission given in WGS84 plans through the API, answers in both frames, and exports."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime

import geojson
from pymavlink import mavwp

from app.jobs.plan import run_plan
from services.geo import LocalFrame
from tests.integration.service.conftest import ASV_MISSION, Api

ORIGIN = {"lat": 58.97, "lon": 5.73}


def _wgs84_mission() -> dict:
    f = LocalFrame(ORIGIN["lat"], ORIGIN["lon"])
    return {
        **ASV_MISSION,
        "origin": ORIGIN,
        "frame": "wgs84",
        "start": [*f.to_latlon(0.0, 0.0), 0.0],
        "goal": list(f.to_latlon(5.0, 1.0)),
        "boxes": [{"center": list(f.to_latlon(2.5, -2.0)), "half": [0.5, 0.5], "label": "buoy"}],
    }


def _plan(api: Api, body: dict) -> str:
    r = api.client.post("/v1/missions", json=body, headers=api.h("operator"))
    assert r.status_code in (200, 201, 202), r.text
    pid = r.json()["id"]
    run_plan(api.rt, pid)
    return pid


def test_wgs84_mission_plans_and_exports(api: Api, tmp_path) -> None:
    c, h = api.client, api.h("viewer")
    pid = _plan(api, _wgs84_mission())
    plan = c.get(f"/v1/plans/{pid}", headers=h).json()
    assert plan["status"] == "succeeded" and plan["origin"] == ORIGIN
    ned, ll = plan["predicted_path"], plan["predicted_path_wgs84"]
    assert len(ned) == len(ll) and ned[0][:2] == [0.0, 0.0]
    frame = LocalFrame(ORIGIN["lat"], ORIGIN["lon"])
    for p, q in zip(ned, ll, strict=True):
        assert math.dist(p[:2], frame.to_ned(q[0], q[1])) < 0.01
    assert set(plan["links"]) >= {"export_qgc-plan", "export_waypoints", "export_geojson"}

    # a vessel's report puts a point on the executed track
    state = [1.0, 0.1, 0.1, 0.5, 0.0, 0.0, 20.0, 20.0, 0.99, 0.0]
    rep = {"step_index": 0, "seq": 1, "timestamp": datetime.now(UTC).isoformat(), "state": state}
    assert c.post(f"/v1/plans/{pid}/replan", json=rep, headers=api.h("vessel")).status_code == 200

    r = c.get(f"/v1/plans/{pid}/export/waypoints", headers=h)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    assert 'filename="short-leg.waypoints"' in r.headers["content-disposition"]
    (tmp_path / "m.waypoints").write_text(r.text)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "m.waypoints")) >= 2
    last = loader.wp(loader.count() - 1)
    end = frame.to_ned(last.x, last.y)
    assert math.dist(end, ned[-1][:2]) < 0.01

    plan_doc = c.get(f"/v1/plans/{pid}/export/qgc-plan", headers=h).json()
    assert plan_doc["fileType"] == "Plan" and plan_doc["mission"]["vehicleType"] == 11
    assert len(plan_doc["geoFence"]["polygons"]) == 1

    r = c.get(f"/v1/plans/{pid}/export/geojson", headers=h)
    assert r.headers["content-type"].startswith("application/geo+json")
    obj = geojson.loads(r.text)
    assert obj.is_valid
    kinds = [f["properties"]["kind"] for f in obj["features"]]
    assert "executed_track" in kinds and "obstacle" in kinds


def test_export_and_frame_errors(api: Api) -> None:
    c = api.client
    pid = _plan(api, ASV_MISSION)  # no origin
    r = c.get(f"/v1/plans/{pid}/export/geojson", headers=api.h("viewer"))
    assert r.status_code == 409 and "origin" in r.json()["detail"]
    assert (
        "export_geojson" not in c.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()["links"]
    )
    assert c.get(f"/v1/plans/{pid}/export/kml", headers=api.h("viewer")).status_code == 422
    assert c.get(f"/v1/plans/{pid}/export/geojson").status_code == 401
    other = c.get(f"/v1/plans/{pid}/export/geojson", headers=api.h("other_vessel"))
    assert other.status_code == 404
    ops = api.h("operator")
    body = {**_wgs84_mission(), "origin": None}
    r = c.post("/v1/missions", json=body, headers=ops)
    assert r.status_code == 422 and "origin" in json.dumps(r.json())
    body = {**_wgs84_mission(), "goal": [95.0, 5.73]}
    r = c.post("/v1/missions", json=body, headers=ops)
    assert r.status_code == 422 and "goal: latitude 95" in json.dumps(r.json())
    far = {**_wgs84_mission(), "goal": [59.97, 5.73]}  # 111 km north
    r = c.post("/v1/missions", json=far, headers=ops)
    assert r.status_code == 422 and "workspace" in json.dumps(r.json())
