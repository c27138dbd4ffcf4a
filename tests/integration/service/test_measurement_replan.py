"""Replans from what a vessel measures: the estimated states, their flags, mid-step reports,
and bad telemetry refused with the field named while the plan stays as it was."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime, timedelta

import pytest

from app.db import Plan, Telemetry
from app.jobs.plan import run_plan
from services.geo import LocalFrame
from tests.integration.service.conftest import ASV_MISSION, Api

ORIGIN = {"lat": 58.97, "lon": 5.73}
FRAME = LocalFrame(ORIGIN["lat"], ORIGIN["lon"])


def _now(dt: float = 0.0) -> str:
    return (datetime.now(UTC) + timedelta(seconds=dt)).isoformat()


@pytest.fixture
def planned(api: Api) -> str:
    body = {**ASV_MISSION, "origin": ORIGIN}
    pid = api.client.post("/v1/missions", json=body, headers=api.h("operator")).json()["id"]
    run_plan(api.rt, pid)
    return pid


def _measurement(north: float = 1.0, east: float = 0.1) -> dict:
    lat, lon = FRAME.to_latlon(north, east)
    return {
        "lat": lat,
        "lon": lon,
        "heading_deg": 5.0,
        "speed_m_s": 0.5,
        "course_deg": 4.0,
        "yaw_rate_rad_s": 0.01,
    }


def _post(api: Api, pid: str, body: dict):
    return api.client.post(f"/v1/plans/{pid}/replan", json=body, headers=api.h("vessel"))


def test_a_measurement_replans_with_its_states_flagged(api: Api, planned: str) -> None:
    rep = {"step_index": 0, "seq": 1, "timestamp": _now(), "measurement": _measurement()}
    r = _post(api, planned, rep)
    assert r.status_code == 200, r.text
    d = r.json()
    src = d["state_sources"]
    assert [src[n] for n in ("x", "y", "psi", "u", "v", "r")] == ["measured"] * 6
    assert [src[n] for n in ("n_p", "n_s", "soc", "e_psi")] == ["estimated"] * 4
    x, y, psi, u, v = d["state"][:5]
    assert math.hypot(x - 1.0, y - 0.1) < 0.01 and psi == pytest.approx(math.radians(5.0), abs=1e-6)
    # 0.5 m/s on course 4 deg, heading 5 deg: forward, drifting 1 deg to port
    assert u == pytest.approx(0.5 * math.cos(math.radians(1)), abs=2e-6)
    assert v == pytest.approx(-0.5 * math.sin(math.radians(1)), abs=2e-6)
    assert 0.99 < d["state"][8] < 1.0  # a few seconds of thrust
    with api.rt.db.session() as s:
        t = s.query(Telemetry).filter_by(plan_id=planned).one()
        assert t.measurement["heading_deg"] == 5.0 and len(t.state) == 10
    full = {"step_index": 1, "seq": 2, "timestamp": _now(), "state": d["state"]}
    d2 = _post(api, planned, full).json()
    assert set(d2["state_sources"].values()) == {"reported"}


def test_a_report_mid_step_retimes_that_step(api: Api, planned: str) -> None:
    steps = api.client.get(f"/v1/plans/{planned}", headers=api.h("viewer")).json()["steps"]
    half = steps[0]["duration"] / 2
    m = {**_measurement(0.2, 0.0), "battery_remaining_pct": 97.0}
    rep = {"step_index": 0, "elapsed_s": half, "seq": 1, "timestamp": _now(), "measurement": m}
    d = _post(api, planned, rep).json()
    assert d["elapsed_s"] == half and len(d["remaining_steps"]) == len(steps)
    assert d["remaining_steps"][0]["macro"] == steps[0]["macro"]
    assert d["state_sources"]["soc"] == "measured" and d["state"][8] == pytest.approx(0.97)
    with api.rt.db.session() as s:
        ex = s.get(Plan, planned).execution
    assert ex["executed_index"] == -1
    assert ex["durations"][0] == pytest.approx(half + d["remaining_steps"][0]["duration"], abs=2e-3)
    # the step's end report is still welcome after a mid-step one, a mid-step one after it not
    end = {"step_index": 0, "seq": 2, "timestamp": _now(), "measurement": _measurement()}
    assert _post(api, planned, end).status_code == 200
    late = {**rep, "seq": 3, "timestamp": _now()}
    assert _post(api, planned, late).status_code == 409


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"heading_deg": 400.0}, "measurement.heading_deg"),
        ({"lat": 59.02}, "measurement.lat"),  # 5.6 km north of the plan
        ({"yaw_rate_rad_s": float("nan")}, "measurement.yaw_rate_rad_s"),
        ({"speed_m_s": None}, "measurement"),
        ({"north_m": 1.0}, "measurement"),
        ({"thruster_pwm_us": [1500, 2400]}, "measurement.thruster_pwm_us"),
        ({"thruster_fraction": [0.1, 0.1, 0.1]}, "measurement.thruster_fraction"),
    ],
)
def test_bad_telemetry_is_422_naming_the_field(
    api: Api, planned: str, patch: dict, field: str
) -> None:
    m = {k: v for k, v in {**_measurement(), **patch}.items() if v is not None}
    rep = {"step_index": 0, "seq": 1, "timestamp": _now(), "measurement": m}
    r = api.client.post(
        f"/v1/plans/{planned}/replan",
        content=json.dumps(rep),  # NaN as a careless client writes it
        headers={**api.h("vessel"), "content-type": "application/json"},
    )
    assert r.status_code == 422, r.text
    fields = [e["field"] for e in r.json().get("errors", [])]
    assert any(f == field or f.startswith(field) for f in fields), r.json()
    with api.rt.db.session() as s:
        assert s.get(Plan, planned).execution["last_seq"] is None
        assert s.query(Telemetry).filter_by(plan_id=planned).count() == 0


def test_old_timestamps_and_two_forms_are_refused(api: Api, planned: str) -> None:
    ok = {"step_index": 0, "seq": 1, "timestamp": _now(), "measurement": _measurement()}
    assert _post(api, planned, ok).status_code == 200
    older = {**ok, "seq": 2, "step_index": 1, "timestamp": _now(-30)}
    r = _post(api, planned, older)
    assert r.status_code == 422 and "older than the last report" in r.json()["detail"]
    both = {**ok, "seq": 3, "step_index": 1, "state": [0.0] * 10}
    assert _post(api, planned, both).status_code == 422
    ned_no_origin = {"step_index": 1, "seq": 4, "timestamp": _now(), "measurement": _measurement()}
    pid = api.client.post("/v1/missions", json=ASV_MISSION, headers=api.h("operator")).json()["id"]
    run_plan(api.rt, pid)
    r = _post(api, pid, {**ned_no_origin, "step_index": 0})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "measurement.lat"


def _drifted(path: list[list[float]], t: int, drift: float) -> dict:
    """What a vessel ``drift`` m/s east of the predicted track reports ``t`` s in."""
    (n0, e0), (n1, e1) = path[t - 1][:2], path[t + 1][:2]
    return {
        "north_m": path[t][0],
        "east_m": path[t][1] + drift * t,
        "heading_deg": math.degrees(math.atan2(e1 - e0, n1 - n0)) % 360.0,
        "velocity_ned_m_s": [(n1 - n0) / 2, (e1 - e0) / 2 + drift],
        "yaw_rate_rad_s": 0.0,
    }


@pytest.mark.parametrize("drift", [0.05, 0.3])
def test_a_drift_the_plan_did_not_expect_is_fitted_as_current(
    api: Api, planned: str, drift: float
) -> None:
    """Reported ``drift`` m/s east of the predicted track: the fit finds an eastward current.
    0.05 m/s over a few seconds is within navigation noise and is not planned with; 0.3 m/s is,
    and the rest is planned in it. The next report builds on the stored fit."""
    plan = api.client.get(f"/v1/plans/{planned}", headers=api.h("viewer")).json()
    durs = [st["duration"] for st in plan["steps"]]
    k = max(range(len(durs)), key=durs.__getitem__)  # reports inside the longest step
    path = plan["predicted_path"]  # 1 Hz predicted positions
    t1 = round(sum(durs[:k]) + durs[k] / 3)  # s from the plan's start
    t2 = round(sum(durs[:k]) + 2 * durs[k] / 3)
    assert t1 >= 2 and t2 > t1 and t2 < sum(durs[: k + 1]) - 0.5
    answers = []
    for seq, t in ((1, t1), (2, t2)):
        rep = {"step_index": k, "elapsed_s": t - sum(durs[:k]), "seq": seq}
        rep |= {"timestamp": _now(), "measurement": _drifted(path, t, drift)}
        r = _post(api, planned, rep)
        assert r.status_code == 200, r.text
        answers.append(r.json()["adaptation"])
    first, second = answers
    north, east = first["current_offset_ned_m_s"]
    assert first["intervals"] == 1 and east > abs(north) and east > drift / 3, first
    assert max(first["std_m_s"]) < 0.1  # tighter than the prior
    assert first["planned_with"] == (drift > 0.1), first
    planned_in = [north, east] if drift > 0.1 else [0.0, 0.0]
    assert first["current_ned_m_s"][:2] == pytest.approx(planned_in, abs=1e-4)  # mission: still
    assert second["intervals"] == 2 and max(second["std_m_s"]) <= max(first["std_m_s"])
    with api.rt.db.session() as s:
        stored = s.get(Plan, planned).execution["adaptation"]
    # read at the second report (the step's end, when the first replan shortened it)
    assert stored["intervals"] == 2 and t1 < stored["elapsed_s"] <= t2 + 1e-6
