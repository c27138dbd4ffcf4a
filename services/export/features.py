"""A plan as a GeoJSON FeatureCollection (RFC 7946: WGS84, positions ``[lon, lat(, elev)]``,
polygon outer rings closed and counter-clockwise), styled with simplestyle-spec 1.1 properties
(``stroke``, ``stroke-width``, ``fill``, ``fill-opacity``, ``marker-color``), the form
Cockpit's map overlay and most web maps take. Elevation is minus the depth (AUV)."""

from __future__ import annotations

from services.domain import Box, Mission
from services.geo import LocalFrame

PREDICTED = "#1f77b4"
EXECUTED = "#2ca02c"
OBSTACLE = "#d62728"


def _pos(frame: LocalFrame, p: list[float]) -> list[float]:
    lat, lon = frame.to_latlon(p[0], p[1])
    return [round(lon, 8), round(lat, 8)] + ([round(-p[2], 3)] if len(p) > 2 else [])


def _feature(geometry: dict, **props: object) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def _line(frame: LocalFrame, pts: list[list[float]], **props: object) -> dict:
    coords = [_pos(frame, p) for p in pts]
    if len(coords) == 1:
        return _feature({"type": "Point", "coordinates": coords[0]}, **props)
    return _feature({"type": "LineString", "coordinates": coords}, **props)


def _box(frame: LocalFrame, b: Box, k: int) -> dict:
    ring = [_pos(frame, [x, y])[:2] for x, y in b.footprint()]
    props: dict[str, object] = {"kind": "obstacle", "name": b.label or f"box {k}"}
    if len(b.center) > 2:
        props["depth_m"] = [b.center[2] - b.half[2], b.center[2] + b.half[2]]
    return _feature(
        {"type": "Polygon", "coordinates": [ring + [ring[0]]]},
        **props,
        stroke=OBSTACLE,
        fill=OBSTACLE,
        **{"fill-opacity": 0.35, "stroke-width": 1},
    )


def feature_collection(
    mission: Mission, path: list[list[float]], track: list[list[float]], name: str
) -> dict:
    """Predicted path, executed ``track`` (reported positions, NED m; omitted when empty),
    obstacle boxes, start and goal."""
    if mission.origin is None:
        raise ValueError("the mission has no origin (WGS84): give origin {lat, lon} to export")
    frame = LocalFrame(mission.origin.lat, mission.origin.lon)
    feats = [
        _line(
            frame, path, kind="predicted_path", name=name, stroke=PREDICTED, **{"stroke-width": 3}
        )
    ]
    if track:
        feats.append(
            _line(frame, track, kind="executed_track", stroke=EXECUTED, **{"stroke-width": 2})
        )
    feats += [_box(frame, b, k) for k, b in enumerate(mission.boxes)]
    start = mission.start[: mission.dim]
    for kind, p, color in (("start", start, EXECUTED), ("goal", mission.goal, OBSTACLE)):
        feats.append(
            _feature(
                {"type": "Point", "coordinates": _pos(frame, p)},
                kind=kind,
                name=kind,
                **{"marker-color": color},
            )
        )
    return {"type": "FeatureCollection", "features": feats}
