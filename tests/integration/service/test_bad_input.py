"""Input found to give a 500 or a misleading answer: each is now a 4xx naming the field, or a
plan whose verdict says it is unsafe."""

from __future__ import annotations

import base64
import copy
import json
import struct
import zlib
from datetime import UTC, datetime, timedelta

import pytest

from app.jobs.plan import run_plan
from tests.integration.service.conftest import ASV_MISSION, Api


def _png_header_only(w: int, h: int) -> bytes:
    """A tiny PNG that declares ``w`` x ``h`` pixels (a decompression bomb's header)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0"))
        + chunk(b"IEND", b"")
    )


def _post(api: Api, body: dict):
    return api.client.post(
        "/v1/missions",
        content=json.dumps(body),
        headers={**api.h("operator"), "content-type": "application/json"},
    )


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        (
            {"boxes": [{"center": [0.5, 0.0], "half": [1.0, 1.0], "label": "T1"}]},
            "start is inside obstacle box 0 (T1)",
        ),
        ({"start": [0.0, 0.0, 1e300]}, "start[2] (heading)"),
        (
            {"boxes": [{"center": [3.0, -2.0], "half": [0.5, 0.5], "label": "\udfff"}]},
            "boxes.0.label",
        ),
        (
            {"boxes": [{"center": [3.0, -2.0], "half": [0.5, 0.5], "label": "x" * 500}]},
            "boxes.0.label",
        ),
        ({"name": "a\u0000b"}, "name"),
    ],
)
def test_missions_refused_at_the_door(api: Api, patch: dict, field: str) -> None:
    r = _post(api, {**copy.deepcopy(ASV_MISSION), **patch})
    assert r.status_code == 422, r.text
    assert field in r.json()["detail"], r.json()


def test_a_lone_surrogate_anywhere_is_a_4xx_never_a_500(api: Api) -> None:
    r = _post(api, {**ASV_MISSION, "\udfff": 1})  # an unknown member echoed in the error
    assert r.status_code == 422, r.text
    r = api.client.get("/v1/plans?vehicle=%ED%BF%BF", headers=api.h("viewer"))
    assert r.status_code == 422


def test_a_decompression_bomb_map_is_422(api: Api) -> None:
    bomb = _png_header_only(30000, 30000)
    body = {
        "image_base64": base64.b64encode(bomb).decode(),
        "georef": {"top_left_ned": [0.0, 0.0], "m_per_px": 0.1},
    }
    r = api.client.post("/v1/maps", json=body, headers=api.h("operator"))
    assert r.status_code == 422, r.text
    assert "cannot be read" in r.json()["detail"], r.text


def test_a_plan_predicted_to_miss_says_so(api: Api) -> None:
    # Nominal kinematic durations (no world model) in a strong cross current: the boat is
    # predicted to be set far off the goal.
    body = {**ASV_MISSION, "planner": "no_wm", "environment": {"current_ned": [0.0, 0.6]}}
    pid = _post(api, body).json()["id"]
    run_plan(api.rt, pid)
    plan = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()
    assert plan["status"] == "succeeded"
    s = plan["safety"]
    assert s["safe"] is False and s["warnings"], s


def _planned(api: Api) -> tuple[str, list[dict]]:
    pid = _post(api, ASV_MISSION).json()["id"]
    run_plan(api.rt, pid)
    plan = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()
    assert plan["status"] == "succeeded", plan
    return pid, plan["steps"]


def _now(**delta: float) -> str:
    return (datetime.now(UTC) + timedelta(**delta)).isoformat()


STATE = [1.0, 0.1, 0.1, 0.5, 0.0, 0.0, 20.0, 20.0, 0.99, 0.0]


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"state": [1.0, 0.1, 0.1, 1e4, 0, 0, 20, 20, 0.99, 0]}, "state[3]"),  # u = 10 km/s
        ({"state": [1.0, 0.1, 0.1, 0.5, 0, 0, 20, 20, 1.5, 0]}, "state[8]"),  # soc 150 %
        ({"state": [1.0, 0.1, 0.1, 0.5, 0, 0, 900, 20, 0.99, 0]}, "state[6]"),  # 900 N thrust
        ({"timestamp": "1970-01-01T00:00:00Z"}, "timestamp"),
        ({"timestamp": "2099-01-01T00:00:00Z"}, "timestamp"),
    ],
)
def test_implausible_reports_are_422_and_leave_the_plan(api: Api, patch: dict, field: str) -> None:
    pid, steps = _planned(api)
    rep = {"step_index": 0, "seq": 1, "timestamp": _now(), "state": STATE, **patch}
    r = api.client.post(f"/v1/plans/{pid}/replan", json=rep, headers=api.h("vessel"))
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["field"] == field, r.json()
    after = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()["steps"]
    assert after == steps


def test_reports_never_go_back_in_steps_or_time(api: Api) -> None:
    pid, _ = _planned(api)
    c, h = api.client, api.h("vessel")
    first = {"step_index": 1, "seq": 1, "timestamp": _now(), "state": STATE}
    assert c.post(f"/v1/plans/{pid}/replan", json=first, headers=h).status_code == 200
    back = {**first, "seq": 2, "step_index": 0, "timestamp": _now()}
    r = c.post(f"/v1/plans/{pid}/replan", json=back, headers=h)
    assert r.status_code == 409 and "already reported executed" in r.json()["detail"]
    older = {**first, "seq": 3, "timestamp": _now(seconds=-60)}
    r = c.post(f"/v1/plans/{pid}/replan", json=older, headers=h)
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "timestamp"


def test_a_vessel_at_the_goal_is_told_so(api: Api) -> None:
    pid, steps = _planned(api)
    at_goal = [4.8, 1.1, 0.2, 0.3, 0.0, 0.0, 10.0, 10.0, 0.98, 0.0]  # 0.22 m from [5, 1]
    rep = {"step_index": 0, "seq": 1, "timestamp": _now(), "state": at_goal}
    d = api.client.post(f"/v1/plans/{pid}/replan", json=rep, headers=api.h("vessel")).json()
    assert d["goal_reached"] is True and d["accepted"] is True, d
    assert abs(d["measured_d_goal_m"] - 0.2236) < 1e-3
    assert [s["duration"] for s in d["remaining_steps"]] == [0.0] * (len(steps) - 1)
    assert "goal reached" in d["reason"]


def _events(api: Api, pid: str, **headers: str) -> list[tuple[int, dict]]:
    url = f"/v1/plans/{pid}/events" + ("?follow=true" if headers.pop("follow", "") else "")
    out, eid = [], None
    with api.client.stream("GET", url, headers={**api.h("viewer"), **headers}) as s:
        for line in s.iter_lines():
            if line.startswith("id: "):
                eid = int(line[4:])
            elif line.startswith("data: "):
                out.append((eid, json.loads(line[6:])))
    return out


def test_events_resume_after_last_event_id_and_follow_the_replans(api: Api) -> None:
    pid, steps = _planned(api)
    first = _events(api, pid)
    v = first[-1][0]
    assert first[-1][1]["status"] == "succeeded"
    assert _events(api, pid, **{"Last-Event-ID": str(v)}) == []  # nothing new: ends at once
    h = api.h("vessel")
    for i in (0, len(steps) - 1):  # the first step, then the last: the execution is over
        rep = {"step_index": i, "seq": i + 1, "timestamp": _now(), "state": STATE}
        assert api.client.post(f"/v1/plans/{pid}/replan", json=rep, headers=h).status_code == 200
    followed = _events(api, pid, follow="1", **{"Last-Event-ID": str(v)})
    assert [e for e, _ in followed] == [v + 2]


def test_weak_etags_match_and_booleans_are_not_numbers(api: Api) -> None:
    pid, _ = _planned(api)
    r = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer"))
    strong = r.headers["ETag"].removeprefix("W/")
    again = api.client.get(
        f"/v1/plans/{pid}", headers={**api.h("viewer"), "If-None-Match": f'"x", {strong}'}
    )
    assert again.status_code == 304
    bad = {**ASV_MISSION, "boxes": [{"center": [True, 0.0], "half": [1.0, 1.0]}]}
    r = _post(api, bad)
    assert r.status_code == 422 and "boxes[0].center[0]: true/false is not a number" in r.text
    rep = {"step_index": True, "seq": 1, "timestamp": _now(), "state": STATE}
    r = api.client.post(f"/v1/plans/{pid}/replan", json=rep, headers=api.h("vessel"))
    assert r.status_code == 422 and "step_index" in r.json()["detail"]
    ok = {**ASV_MISSION, "options": {"use_llm": False}}  # a real boolean is fine
    assert _post(api, ok).status_code == 202
