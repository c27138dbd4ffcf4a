"""Input found to give a 500 or a misleading answer: each is now a 4xx naming the field, or a
plan whose verdict says it is unsafe."""

from __future__ import annotations

import base64
import copy
import json
import struct
import zlib

import pytest

from app.jobs import run_plan
from tests.integration.service.conftest import ASV_MISSION, Api


def _png_header_only(w: int, h: int) -> bytes:
    """A tiny PNG that declares ``w`` x ``h`` pixels (a decompression bomb's header)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0"))
            + chunk(b"IEND", b""))  # fmt: skip


def _post(api: Api, body: dict):
    return api.client.post(
        "/v1/missions",
        content=json.dumps(body),
        headers={**api.h("operator"), "content-type": "application/json"},
    )


@pytest.mark.parametrize(("patch", "field"), [
    ({"boxes": [{"center": [0.5, 0.0], "half": [1.0, 1.0], "label": "T1"}]},
     "start is inside obstacle box 0 (T1)"),
    ({"start": [0.0, 0.0, 1e300]}, "start[2] (heading)"),
    ({"boxes": [{"center": [3.0, -2.0], "half": [0.5, 0.5], "label": "\udfff"}]},
     "boxes.0.label"),
    ({"boxes": [{"center": [3.0, -2.0], "half": [0.5, 0.5], "label": "x" * 500}]},
     "boxes.0.label"),
    ({"name": "a\u0000b"}, "name"),
])  # fmt: skip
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
    body = {"image_base64": base64.b64encode(bomb).decode(),
            "georef": {"top_left_ned": [0.0, 0.0], "m_per_px": 0.1}}  # fmt: skip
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
