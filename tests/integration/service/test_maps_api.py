"""Maps over HTTP: upload, the ingest job (chart classifier, scenario forecast, real Bolt
graph), the result, missions on map_id, bad input, the graph down."""

from __future__ import annotations

import base64
import copy
import math

import pytest
from fastapi.testclient import TestClient

from app.api import create_app
from app.auth import create_key
from app.db import Database, MapRecord, Plan
from app.jobs.errors import TransientJobError
from app.jobs.maps import run_map
from app.jobs.plan import run_plan
from app.migrate import upgrade
from app.runtime import Runtime
from app.settings import Settings
from services.geo import LocalFrame
from tests.integration.service.conftest import Api, slalom_chart_upload, worker_heartbeat


def _settings(db_url: str, graph, **kw) -> Settings:
    return Settings(
        database_url=db_url,
        ollama_host="http://127.0.0.1:9",
        compile=False,
        neo4j_uri=graph.uri,
        neo4j_user=graph.user,
        neo4j_password=graph.password,
        neo4j_database=graph.database,
        **kw,
    )


@pytest.fixture
def mapi(db_url: str, graph_server) -> Api:
    upgrade(db_url)
    rt = Runtime(_settings(db_url, graph_server), Database(db_url))
    keys = {
        r: create_key(rt.db, r, "bb1" if r == "vessel" else None)[1]
        for r in ("operator", "viewer", "vessel")
    }
    with TestClient(create_app(rt)) as client:
        yield Api(client, rt, keys)
    rt.db.dispose()


@pytest.fixture(scope="module")
def slalom_upload() -> dict:
    return slalom_chart_upload()


def test_map_ingest_end_to_end_and_a_mission_on_it(mapi: Api, slalom_upload: dict) -> None:
    c = mapi.client
    r = c.post("/v1/maps", json=slalom_upload, headers=mapi.h("operator"))
    assert r.status_code == 202, r.text
    map_id = r.json()["id"]
    assert r.headers["Location"] == f"/v1/maps/{map_id}" and r.json()["status"] == "queued"
    assert c.get(f"/v1/maps/{map_id}", headers=mapi.h("viewer")).json()["status"] == "queued"
    # a mission on a map that is not ready yet: 409, nothing queued
    mission = {
        "platform": "asv",
        "vehicle_id": "bb1",
        "name": "slalom-on-map",
        "start": slalom_upload["start"],
        "goal": slalom_upload["goal"],
        "map_id": map_id,
        "options": {"use_llm": False, "budget": {"cd_rounds": 1, "adam_iters": 0}},
    }
    early = c.post("/v1/missions", json=mission, headers=mapi.h("operator"))
    assert early.status_code == 409 and "still queued" in early.json()["detail"]

    run_map(mapi.rt, map_id)  # the worker's job body, in-process
    doc = c.get(f"/v1/maps/{map_id}", headers=mapi.h("viewer")).json()
    assert doc["status"] == "succeeded", doc
    assert doc["classifier"] == "chart"  # Ollama is down in tests: said, not silent
    assert "VLM unavailable" in doc["result"]["classifier_notes"][0]
    assert doc["forecast_source"] == "scenario"
    assert doc["class_counts"]["surface_obstacle"] > 10 and len(doc["boxes"]) >= 2
    assert doc["summary"] and doc["guard_ratio"] == 0.5
    g = doc["result"]["graph"]
    assert g["cells"] == sum(doc["class_counts"].values()) and g["obstacles"] == len(doc["boxes"])
    assert mapi.rt.graph().counts(map_id)["part_of"] == g["part_of"] > 0
    etag = c.get(f"/v1/maps/{map_id}", headers=mapi.h("viewer")).headers["ETag"]
    again = c.get(f"/v1/maps/{map_id}", headers={**mapi.h("viewer"), "If-None-Match": etag})
    assert again.status_code == 304
    listed = c.get("/v1/maps?limit=1", headers=mapi.h("viewer")).json()
    assert [m["id"] for m in listed["items"]] == [map_id] and listed["next_cursor"] is None
    # what a map view draws: the raster where it lies, each classified cell with its class
    cells = c.get(f"/v1/maps/{map_id}/cells", headers=mapi.h("viewer")).json()
    assert len(cells["cells"]) == g["cells"]
    assert cells["top_left_ned"] == pytest.approx(slalom_upload["georef"]["top_left_ned"])
    rows = cells["height_px"] * cells["m_per_px"] / cells["cell_m"]
    assert all(0 <= r < rows and 0 <= conf <= 1 for r, _, _, conf, _ in cells["cells"])
    surface = sum(k == "surface_obstacle" for _, _, k, _, _ in cells["cells"])
    assert surface == doc["class_counts"]["surface_obstacle"]
    assert any(turbine for *_, turbine in cells["cells"])
    image = c.get(f"/v1/maps/{map_id}/image", headers=mapi.h("viewer"))
    assert image.headers["content-type"] == "image/png"
    assert image.content == base64.b64decode(slalom_upload["image_base64"])
    assert c.get(f"/v1/maps/{map_id}/image").status_code == 401

    r = c.post("/v1/missions", json=mission, headers=mapi.h("operator"))
    assert r.status_code == 202, r.text
    pid = r.json()["id"]
    with mapi.rt.db.session() as s:
        stored = s.get(Plan, pid).mission
    assert len(stored["boxes"]) == len(doc["boxes"])
    assert stored["terrain_summary"] == doc["summary"]
    assert stored["environment"]["wave_hs"] == pytest.approx(doc["max_wave_hs"])
    assert "grid" not in doc["result"]  # kept for the plan check, not served
    run_plan(mapi.rt, pid)
    plan = c.get(f"/v1/plans/{pid}", headers=mapi.h("viewer")).json()
    assert plan["status"] == "succeeded", plan
    check = plan["map_check"]
    assert check["map_id"] == map_id and check["status"] in ("ok", "warning")
    assert (check["unmapped_points"] == 0) == (check["status"] == "ok")


def test_rough_sea_on_the_map_raises_the_guard_threshold(mapi: Api, slalom_upload: dict) -> None:
    up = copy.deepcopy(slalom_upload)
    up["environment"]["wave_hs"] = 1.6
    map_id = mapi.client.post("/v1/maps", json=up, headers=mapi.h("operator")).json()["id"]
    run_map(mapi.rt, map_id)
    doc = mapi.client.get(f"/v1/maps/{map_id}", headers=mapi.h("viewer")).json()
    assert doc["max_wave_hs"] == 1.6 and doc["guard_ratio"] == 0.7
    assert "conservative replanning" in doc["summary"]


def test_a_georeferenced_map_gives_both_frames_and_its_origin(
    mapi: Api, slalom_upload: dict
) -> None:
    up = copy.deepcopy(slalom_upload)
    up["georef"]["origin_latlon"] = [58.97, 5.73]
    c, ops = mapi.client, mapi.h("operator")
    map_id = c.post("/v1/maps", json=up, headers=ops).json()["id"]
    run_map(mapi.rt, map_id)
    doc = c.get(f"/v1/maps/{map_id}", headers=mapi.h("viewer")).json()
    res = doc["result"]
    assert res["origin"] == {"lat": 58.97, "lon": 5.73}
    frame = LocalFrame(58.97, 5.73)
    assert len(res["boxes_wgs84"]) == len(doc["boxes"])
    for b, g in zip(doc["boxes"], res["boxes_wgs84"], strict=True):
        assert math.dist(b["center"], frame.to_ned(*g["center"])) < 0.01 and b["half"] == g["half"]
    mission = {
        "platform": "asv",
        "vehicle_id": "bb1",
        "start": up["start"],
        "goal": up["goal"],
        "map_id": map_id,
        "options": {"use_llm": False},
    }
    pid = c.post("/v1/missions", json=mission, headers=ops).json()["id"]
    with mapi.rt.db.session() as s:
        assert s.get(Plan, pid).mission["origin"] == {"lat": 58.97, "lon": 5.73}
    moved = {**mission, "origin": {"lat": 58.98, "lon": 5.73}}  # 1.1 km away
    r = c.post("/v1/missions", json=moved, headers=ops)
    assert r.status_code == 422 and "from the map's origin" in r.json()["detail"]


@pytest.mark.parametrize(
    "patch, field, msg",
    [
        ({"image_base64": "!!!!not-base64!!!!"}, "body", "not valid base64"),
        (
            {"image_base64": base64.b64encode(b"GIF89a" + b"\0" * 40).decode()},
            "body",
            "cannot be read",
        ),
        ({"goal": [400.0, 0.0]}, "body", "outside the map"),
        ({"georef": {"m_per_px": 0.1}}, "georef", "top_left_ned or top_left_latlon"),
        (
            {
                "georef": {
                    "m_per_px": 0.1,
                    "top_left_ned": [44, -15],
                    "top_left_latlon": [59, 5],
                    "origin_latlon": [59, 5],
                }
            },
            "georef",
            "inconsistent georeference",
        ),
        ({"classifier": "magic"}, "classifier", "'auto' or 'chart'"),
        ({"platform": "auv"}, "platform", "'asv'"),
    ],
)
def test_bad_uploads_are_422_naming_the_problem(
    mapi: Api, slalom_upload: dict, patch, field, msg
) -> None:
    r = mapi.client.post("/v1/maps", json={**slalom_upload, **patch}, headers=mapi.h("operator"))
    assert r.status_code == 422, r.text
    doc = r.json()
    assert any(e["field"] == field and msg in e["message"] for e in doc["errors"]), doc
    with mapi.rt.db.session() as s:
        assert s.query(MapRecord).count() == 0


def test_maps_auth_and_missions_with_bad_map_ids(mapi: Api, slalom_upload: dict) -> None:
    c = mapi.client
    assert c.post("/v1/maps", json=slalom_upload).status_code == 401
    assert c.post("/v1/maps", json=slalom_upload, headers=mapi.h("viewer")).status_code == 403
    assert c.get("/v1/maps/" + "0" * 32, headers=mapi.h("viewer")).status_code == 404
    base = {"platform": "asv", "vehicle_id": "bb1", "start": [0, 0, 0], "goal": [5, 0]}
    r = c.post("/v1/missions", json={**base, "map_id": "0" * 32}, headers=mapi.h("operator"))
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "map_id"
    both = {**base, "map_id": "0" * 32, "boxes": [{"center": [2, 2], "half": [1, 1]}]}
    r = c.post("/v1/missions", json=both, headers=mapi.h("operator"))
    assert r.status_code == 422 and "not both" in r.text
    r = c.post(
        "/v1/missions",
        json={
            **base,
            "platform": "auv",
            "start": [0, 0, 1, 0],
            "goal": [5, 0, 1],
            "map_id": "0" * 32,
        },
        headers=mapi.h("operator"),
    )
    assert r.status_code == 422 and "for the ASV" in r.text


def test_graph_down_retries_then_fails_with_a_reason(
    db_url: str, graph_server, slalom_upload: dict
) -> None:
    upgrade(db_url)
    st = _settings(db_url, graph_server).model_copy(
        update={"neo4j_uri": "bolt://127.0.0.1:9", "graph_timeout_s": 1.0}
    )
    rt = Runtime(st, Database(db_url))
    op = create_key(rt.db, "operator", None)[1]
    with TestClient(create_app(rt)) as client:
        up = {**slalom_upload, "classifier": "chart"}
        map_id = client.post("/v1/maps", json=up, headers={"Authorization": f"Bearer {op}"}).json()[
            "id"
        ]
        with pytest.raises(TransientJobError):
            run_map(rt, map_id, attempt=0, max_attempts=2)  # Procrastinate retries this
        with rt.db.session() as s:
            row = s.get(MapRecord, map_id)
            assert row.status == "running" and row.progress["phase"] == "retrying"
        run_map(rt, map_id, attempt=1, max_attempts=2)  # the last attempt records why
        with rt.db.session() as s:
            row = s.get(MapRecord, map_id)
            assert row.status == "failed" and "retries exhausted" in row.error
            assert "graph database at bolt://127.0.0.1:9" in row.error
        worker_heartbeat(rt)
        ready = client.get("/readyz").json()
        assert ready["status"] == "ready" and ready["checks"]["graph"]["status"] == "down"
    rt.db.dispose()
