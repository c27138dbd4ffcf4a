"""The HTTP API in-process: auth matrix, validation, idempotency, listing, replans."""

from __future__ import annotations

import copy
import json
from datetime import UTC, datetime

import pytest

from app.db import Plan
from app.jobs.plan import run_plan
from tests.integration.service.conftest import ASV_MISSION, Api, worker_heartbeat


def _now() -> str:
    return datetime.now(UTC).isoformat()


def _post(api: Api, body=None, role: str = "operator", **headers):
    # json.dumps writes NaN / Infinity literals, as a careless client would
    return api.client.post(
        "/v1/missions",
        content=json.dumps(body or ASV_MISSION),
        headers={**api.h(role), "content-type": "application/json", **headers},
    )


def test_auth_matrix(api: Api) -> None:
    c = api.client
    assert c.get("/v1/plans").status_code == 401
    assert c.get("/v1/plans", headers={"Authorization": "Bearer wmp_nope"}).status_code == 401
    r = c.get("/v1/plans", headers={"X-API-Key": api.keys["viewer"]})
    assert r.status_code == 200
    expect = {  # role -> (create mission, list plans, cancel)
        "operator": (202, 200),
        "viewer": (403, 200),
        "vessel": (403, 200),
    }
    for role, (create, read) in expect.items():
        assert _post(api, role=role).status_code == create, role
        assert c.get("/v1/plans", headers=api.h(role)).status_code == read, role
    pid = _post(api).json()["id"]
    assert c.post(f"/v1/plans/{pid}/cancel", headers=api.h("viewer")).status_code == 403
    assert c.post(f"/v1/plans/{pid}/cancel", headers=api.h("vessel")).status_code == 403
    replan = {"step_index": 0, "seq": 1, "timestamp": _now(), "state": [0.0] * 10}
    assert (
        c.post(f"/v1/plans/{pid}/replan", json=replan, headers=api.h("operator")).status_code == 403
    )
    # a vessel sees only its own vehicle's plans
    assert (
        c.get(
            f"/v1/plans/{pid}", headers={"Authorization": f"Bearer {api.keys['other_vessel']}"}
        ).status_code
        == 404
    )
    assert c.get(f"/v1/plans/{pid}", headers=api.h("vessel")).status_code == 200
    r = c.post(f"/v1/plans/{pid}/cancel", headers=api.h("operator"))
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert c.post(f"/v1/plans/{pid}/cancel", headers=api.h("operator")).status_code == 409


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"platform": "rov"}, "platform"),
        ({"goal": [2.5, -2.0]}, "goal is inside obstacle box 0"),
        ({"start": [0.0, 0.0]}, "start"),
        ({"goal": [float("nan"), 0.0]}, "goal"),
        ({"goal": [1e9, 0.0]}, "outside the workspace"),
        ({"boxes": [{"center": [9, 9], "half": [1, 1]}] * 65}, "boxes"),
        ({"vehicle_id": "bad id!"}, "vehicle_id"),
        ({"planner": "magic"}, "planner"),
        ({"options": {"budget": {"cd_rounds": 99}}}, "options.budget.cd_rounds"),
    ],
)
def test_bad_missions_are_4xx_naming_the_field(api: Api, patch: dict, field: str) -> None:
    body = {**copy.deepcopy(ASV_MISSION), **patch}
    r = _post(api, body)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert field in r.json()["detail"], r.json()


def test_body_size_limit_and_unknown_plan(api: Api) -> None:
    h = {**api.h("operator"), "content-type": "application/json"}
    r = api.client.post("/v1/missions", content=b"{" + b" " * 300_000 + b"}", headers=h)
    assert r.status_code == 413
    r = api.client.get("/v1/plans/doesnotexist", headers=api.h("viewer"))
    assert r.status_code == 404 and r.json()["title"] == "Not Found"


def test_idempotency_key(api: Api) -> None:
    r1 = _post(api, **{"Idempotency-Key": "k-1"})
    r2 = _post(api, **{"Idempotency-Key": "k-1"})
    assert r1.status_code == r2.status_code == 202
    assert r1.json()["id"] == r2.json()["id"] and r2.headers["Idempotent-Replayed"] == "true"
    other = {**ASV_MISSION, "goal": [6.0, 1.0]}
    assert _post(api, other, **{"Idempotency-Key": "k-1"}).status_code == 422
    with api.rt.db.session() as s:  # a claim still in flight
        from app.db import IdempotencyRecord

        s.add(
            IdempotencyRecord(principal=_principal(api), key="k-2", request_hash=_hash(ASV_MISSION))
        )
    assert _post(api, **{"Idempotency-Key": "k-2"}).status_code == 409
    ids = {p["id"] for p in api.client.get("/v1/plans", headers=api.h("viewer")).json()["items"]}
    assert len(ids) == 1  # nothing created twice


def _principal(api: Api) -> str:
    from sqlalchemy import select

    from app.auth import hash_key
    from app.db import ApiKey

    with api.rt.db.session() as s:
        return s.scalar(select(ApiKey.id).where(ApiKey.key_hash == hash_key(api.keys["operator"])))


def _hash(body: dict) -> str:
    from app.schemas import MissionRequest, body_hash

    return body_hash(MissionRequest.model_validate(body))


def test_list_filters_cursor_and_etag(api: Api) -> None:
    for g in ([5.0, 1.0], [6.0, 1.0], [7.0, 1.0]):
        assert _post(api, {**ASV_MISSION, "goal": g}).status_code == 202
    auv = {
        "platform": "auv",
        "vehicle_id": "rov1",
        "start": [0, 0, 5, 0],
        "goal": [4, 0, 5],
        "options": {"use_llm": False},
    }
    assert _post(api, auv).status_code == 202
    c, h = api.client, api.h("viewer")
    page1 = c.get("/v1/plans?limit=2", headers=h)
    assert page1.status_code == 200 and len(page1.json()["items"]) == 2
    page2 = c.get(f"/v1/plans?limit=2&cursor={page1.json()['next_cursor']}", headers=h).json()
    seen = [p["id"] for p in page1.json()["items"] + page2["items"]]
    assert len(set(seen)) == 4 and page2["next_cursor"] is None
    assert {p["platform"] for p in c.get("/v1/plans?platform=auv", headers=h).json()["items"]} == {
        "auv"
    }
    assert c.get("/v1/plans?vehicle=rov1", headers=h).json()["items"][0]["vehicle_id"] == "rov1"
    assert c.get("/v1/plans?cursor=garbage", headers=h).status_code == 422
    tag = page1.headers["ETag"]
    r = c.get("/v1/plans?limit=2", headers={**h, "If-None-Match": tag})
    assert r.status_code == 304
    _post(api, {**ASV_MISSION, "goal": [8.0, 1.0]})
    assert c.get("/v1/plans?limit=2", headers={**h, "If-None-Match": tag}).status_code == 200


def _planned(api: Api) -> str:
    pid = _post(api).json()["id"]
    run_plan(api.rt, pid)  # the worker's job body, in-process
    plan = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()
    assert plan["status"] == "succeeded", plan
    assert plan["llm"]["status"] == "not_configured" and plan["steps"]
    return pid


def test_replan_guard_duplicates_and_order(api: Api) -> None:
    pid = _planned(api)
    c, h = api.client, api.h("vessel")
    steps = c.get(f"/v1/plans/{pid}", headers=h).json()["steps"]
    state = [1.0, 0.1, 0.1, 0.5, 0.0, 0.0, 20.0, 20.0, 0.99, 0.0]
    rep = {"step_index": 0, "seq": 5, "timestamp": _now(), "state": state}
    r = c.post(f"/v1/plans/{pid}/replan", json=rep, headers=h)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["threshold"] == 0.5 and len(d["remaining_steps"]) == len(steps) - 1
    assert d["accepted"] == (d["new_total_s"] >= 0.5 * d["warm_total_s"])
    again = c.post(f"/v1/plans/{pid}/replan", json=rep, headers=h).json()
    assert again["replayed"] is True and again["remaining_steps"] == d["remaining_steps"]
    changed = {**rep, "state": [s + 0.1 for s in state]}
    assert c.post(f"/v1/plans/{pid}/replan", json=changed, headers=h).status_code == 409
    older = {**rep, "seq": 4, "step_index": 1}
    assert c.post(f"/v1/plans/{pid}/replan", json=older, headers=h).status_code == 409
    rough = {**rep, "seq": 6, "step_index": 1, "wave_hs": 1.5}
    assert c.post(f"/v1/plans/{pid}/replan", json=rough, headers=h).json()["threshold"] == 0.7
    bad = {**rep, "seq": 7, "step_index": 1, "state": [0.0] * 5}
    r = c.post(f"/v1/plans/{pid}/replan", json=bad, headers=h)
    assert r.status_code == 422 and "state" in r.json()["detail"]
    assert (
        c.post(
            f"/v1/plans/{pid}/replan", json={**rep, "seq": 8, "step_index": 40}, headers=h
        ).status_code
        == 422
    )
    with api.rt.db.session() as s:
        assert s.get(Plan, pid).execution["last_seq"] == 6


def test_platforms_health_ready_metrics(api: Api) -> None:
    c = api.client
    doc = c.get("/v1/platforms", headers=api.h("viewer")).json()
    asv = next(p for p in doc["platforms"] if p["platform"] == "asv")
    assert asv["no_sway"] and len(asv["state_names"]) == 10
    assert c.get("/healthz").json()["status"] == "ok"
    r = c.get("/readyz")  # no worker has ever run here: plans would wait forever
    assert r.status_code == 503 and r.json()["checks"]["workers"]["status"] == "down"
    worker_heartbeat(api.rt)
    ready = c.get("/readyz").json()
    assert ready["status"] == "ready" and ready["checks"]["llm"]["status"] == "unavailable"
    assert ready["checks"]["workers"] == {"status": "ok", "alive": 1}
    assert ready["checks"]["models"]["status"] == "ok"  # compile is off here
    m = c.get("/metrics")
    assert m.status_code == 200 and "wmplan_queue_depth" in m.text
