"""QGroundControl ``.plan`` JSON and ``QGC WPL 110`` text of a plan.

Field lists: QGC's "Plan File Format" (fileType, version 1; mission version 2, firmwareType,
vehicleType, cruiseSpeed, hoverSpeed, plannedHomePosition, items of SimpleItems; geoFence
version 2 with exclusion polygons; rallyPoints version 2) and mavlink.io "File Formats" (the WPL
line: index, current, frame, command, param1-4, lat, lon, alt, autocontinue; ArduPilot reads
item 0 as home). Commands from MAVLink's MAV_CMD: NAV_WAYPOINT 16, DO_CHANGE_SPEED 178 (param1
speed type 1 = ground speed, param2 m/s, param3 throttle -1 = unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass

from services.domain import Box, Mission
from services.export.legs import legs, speed_commands
from services.geo import LocalFrame

NAV_WAYPOINT = 16
DO_CHANGE_SPEED = 178
FRAME_GLOBAL = 0  # home: absolute
FRAME_MISSION = 2  # commands without a position
FRAME_GLOBAL_RELATIVE_ALT = 3
FIRMWARE_ARDUPILOT = 3
VEHICLE_TYPE = {"asv": 11, "auv": 12}  # MAV_TYPE_SURFACE_BOAT, MAV_TYPE_SUBMARINE
SPEED_TYPE_GROUND = 1


@dataclass(frozen=True)
class Item:
    """One mission item: ``params`` are MAVLink's param1-7 (5-7 lat, lon, alt for positions)."""

    command: int
    frame: int
    params: tuple[float, ...]


def _frame(mission: Mission) -> LocalFrame:
    if mission.origin is None:
        raise ValueError("the mission has no origin (WGS84): give origin {lat, lon} to export")
    return LocalFrame(mission.origin.lat, mission.origin.lon)


def _global(frame: LocalFrame, p: list[float]) -> tuple[float, float, float]:
    """(lat, lon, alt) of a local point: alt is minus the depth (ArduSub: below the surface)."""
    lat, lon = frame.to_latlon(p[0], p[1])
    return round(lat, 8), round(lon, 8), round(-p[2], 3) if len(p) > 2 else 0.0


def home(mission: Mission) -> tuple[float, float, float]:
    return _global(_frame(mission), mission.start[: mission.dim])


def items(mission: Mission, path: list[list[float]]) -> list[Item]:
    """Speed commands and waypoints at the turn points of the 1 Hz predicted ``path`` (NED m),
    the last waypoint the plan's end; home is not among them."""
    frame = _frame(mission)
    ls = legs(path)
    out: list[Item] = []
    for leg, speed in zip(ls, speed_commands(ls), strict=True):
        if speed is not None:
            out.append(
                Item(DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, speed, -1, 0, 0, 0, 0))
            )
        lat, lon, alt = _global(frame, leg.end)
        out.append(Item(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, 0, lat, lon, alt)))
    return out


def _corners(frame: LocalFrame, b: Box) -> list[list[float]]:
    """A box's horizontal footprint, [lat, lon] corners counter-clockwise seen from above."""
    return [list(_global(frame, [x, y])[:2]) for x, y in b.footprint()]


def qgc_plan(mission: Mission, path: list[list[float]]) -> dict:
    """The ``.plan`` document. Obstacle boxes are exclusion polygons (their horizontal
    footprint: fences are 2-D), and the start is the rally point."""
    frame = _frame(mission)
    its = items(mission, path)
    speeds = [it.params[1] for it in its if it.command == DO_CHANGE_SPEED]
    simple = [
        {
            "type": "SimpleItem",
            "command": it.command,
            "frame": it.frame,
            "params": list(it.params),
            "autoContinue": True,
            "doJumpId": k + 1,
        }
        for k, it in enumerate(its)
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "wmplan",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_ARDUPILOT,
            "vehicleType": VEHICLE_TYPE[mission.platform],
            "cruiseSpeed": speeds[0] if speeds else 0.5,
            "hoverSpeed": 0,
            "plannedHomePosition": list(home(mission)),
            "items": simple,
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [
                {"polygon": _corners(frame, b), "inclusion": False, "version": 1}
                for b in mission.boxes
            ],
        },
        "rallyPoints": {"version": 2, "points": [list(home(mission))]},
    }


def waypoints_text(mission: Mission, path: list[list[float]]) -> str:
    """``QGC WPL 110``: item 0 the home position (absolute frame), then :func:`items`."""
    lat, lon, alt = home(mission)
    rows = [(0, 1, FRAME_GLOBAL, NAV_WAYPOINT, (0, 0, 0, 0, lat, lon, alt))]
    rows += [
        (k + 1, 0, it.frame, it.command, it.params) for k, it in enumerate(items(mission, path))
    ]
    lines = ["QGC WPL 110"]
    for idx, cur, fr, cmd, p in rows:
        lines.append("\t".join(str(v) for v in (idx, cur, fr, cmd, *p, 1)))
    return "\n".join(lines) + "\n"
