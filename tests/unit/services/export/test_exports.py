"""Exports load in the readers operators use: pymavlink's waypoint loader, QGC's `.plan`
field list, a GeoJSON library."""

from __future__ import annotations

import json
import math

import geojson
import pytest
from pymavlink import mavutil, mavwp

from services.domain import Box, LatLon, Mission
from services.export.features import feature_collection
from services.export.legs import TURN_TOLERANCE_M, legs, speed_commands
from services.export.qgc import qgc_plan, waypoints_text
from services.geo import LocalFrame

ORIGIN = LatLon(lat=58.97, lon=5.73)


def _l_path(speed1: float = 0.5, speed2: float = 0.8) -> list[list[float]]:
    """1 Hz: 20 s north at speed1, then east at speed2 for 10 s (a sharp turn at (10, 0))."""
    a = [[speed1 * k, 0.0] for k in range(21)]
    return a + [[a[-1][0], speed2 * k] for k in range(1, 11)]


def _asv(**kw) -> Mission:
    return Mission(
        platform="asv",
        start=[0.0, 0.0, 0.0],
        goal=[10.0, 8.0],
        boxes=[Box(center=[5.0, 4.0], half=[1.0, 2.0], label="tower T1")],
        origin=ORIGIN,
        **kw,
    )


def test_legs_keep_the_turn_points_and_each_legs_speed() -> None:
    ls = legs(_l_path())
    assert [leg.end for leg in ls] == [[10.0, 0.0], [10.0, 8.0]]
    assert [round(leg.speed_mps, 3) for leg in ls] == [0.5, 0.8]
    assert speed_commands(ls) == [0.5, 0.8]
    arc = [[10 * math.sin(k / 10), 10 * (1 - math.cos(k / 10))] for k in range(16)]
    kept = [leg.end for leg in legs(arc)]
    assert 2 < len(kept) < 16  # an arc becomes a few chords, none further than the tolerance
    same = legs(_l_path(0.5, 0.55))
    assert speed_commands(same) == [0.5, None]  # a 5 cm/s change is no new command
    assert TURN_TOLERANCE_M < 0.6


def test_waypoints_file_loads_in_pymavlink(tmp_path) -> None:
    text = waypoints_text(_asv(), _l_path())
    assert text.splitlines()[0] == "QGC WPL 110"
    loader = mavwp.MAVWPLoader()
    (tmp_path / "m.waypoints").write_text(text)
    assert loader.load(str(tmp_path / "m.waypoints")) == 5  # home, speed, waypoint, speed, waypoint
    home = loader.wp(0)
    assert (home.seq, home.command) == (0, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT)
    assert (home.x, home.y) == pytest.approx((ORIGIN.lat, ORIGIN.lon), abs=1e-9)
    cmds = [loader.wp(i).command for i in range(1, 5)]
    assert cmds == [178, 16, 178, 16]
    assert loader.wp(1).param2 == pytest.approx(0.5) and loader.wp(3).param2 == pytest.approx(0.8)
    frame = LocalFrame(ORIGIN.lat, ORIGIN.lon)
    last = loader.wp(4)
    assert last.frame == mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    n, e = frame.to_ned(last.x, last.y)
    assert math.hypot(n - 10.0, e - 8.0) < 0.01


PLAN_KEYS = {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
MISSION_KEYS = {
    "version",
    "firmwareType",
    "vehicleType",
    "cruiseSpeed",
    "hoverSpeed",
    "plannedHomePosition",
    "items",
}
ITEM_KEYS = {"type", "command", "frame", "params", "autoContinue", "doJumpId"}


@pytest.mark.parametrize("platform", ["asv", "auv"])
def test_qgc_plan_has_qgcs_fields(platform: str) -> None:
    if platform == "asv":
        m, path = _asv(), _l_path()
    else:
        m = Mission(
            platform="auv",
            start=[0.0, 0.0, 5.0, 0.0, 0.0, 0.0],
            goal=[10.0, 8.0, 12.0],
            boxes=[Box(center=[5.0, 4.0, 8.0], half=[1.0, 1.0, 3.0])],
            origin=ORIGIN,
        )
        path = [[x, y, 5.0 + 0.2 * k] for k, (x, y) in enumerate(_l_path())]
    doc = json.loads(json.dumps(qgc_plan(m, path)))  # plain JSON, no NaN
    assert set(doc) == PLAN_KEYS and doc["fileType"] == "Plan" and doc["version"] == 1
    mis = doc["mission"]
    assert set(mis) == MISSION_KEYS and mis["version"] == 2 and mis["firmwareType"] == 3
    assert mis["vehicleType"] == (11 if platform == "asv" else 12)
    assert len(mis["plannedHomePosition"]) == 3
    assert mis["plannedHomePosition"][2] == (0.0 if platform == "asv" else -5.0)
    for k, it in enumerate(mis["items"]):
        assert set(it) == ITEM_KEYS and it["type"] == "SimpleItem" and it["doJumpId"] == k + 1
        assert len(it["params"]) == 7 and it["command"] in (16, 178)
        if it["command"] == 16:
            assert it["frame"] == 3
    wps = [it for it in mis["items"] if it["command"] == 16]
    if platform == "auv":
        assert all(w["params"][6] < 0 for w in wps)  # below the surface: negative altitude
    fence = doc["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    (poly,) = fence["polygons"]
    assert poly["inclusion"] is False and len(poly["polygon"]) == 4
    assert doc["rallyPoints"]["version"] == 2 and len(doc["rallyPoints"]["points"][0]) == 3


def _ccw(ring: list[list[float]]) -> bool:
    area = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(ring, ring[1:], strict=False))
    return area > 0


def test_geojson_is_valid_rfc7946_with_styles() -> None:
    m = _asv()
    track = [[0.0, 0.0], [4.0, 0.2], [9.8, 0.4], [10.1, 7.9]]
    doc = feature_collection(m, _l_path(), track, "leg 3")
    obj = geojson.loads(json.dumps(doc))
    assert obj.is_valid, obj.errors()
    kinds = {f["properties"]["kind"]: f for f in doc["features"]}
    assert set(kinds) == {"predicted_path", "executed_track", "obstacle", "start", "goal"}
    path = kinds["predicted_path"]
    assert path["geometry"]["type"] == "LineString" and path["properties"]["stroke"]
    lon, lat = path["geometry"]["coordinates"][-1]
    n, e = LocalFrame(ORIGIN.lat, ORIGIN.lon).to_ned(lat, lon)  # [lon, lat] order
    assert math.hypot(n - 10.0, e - 8.0) < 0.01
    ring = kinds["obstacle"]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) == 5 and _ccw(ring)
    assert kinds["obstacle"]["properties"]["fill"] and kinds["goal"]["properties"]["marker-color"]
    no_track = feature_collection(m, _l_path(), [], "x")
    assert "executed_track" not in {f["properties"]["kind"] for f in no_track["features"]}


def test_exports_need_an_origin() -> None:
    m = _asv().model_copy(update={"origin": None})
    for f in (qgc_plan, waypoints_text):
        with pytest.raises(ValueError, match="origin"):
            f(m, _l_path())
