"""The ingest pipeline: raster + route -> classified corridor cells -> boxes + summary.

Rounds: classify the corridor around the straight line and the geometric candidate routes
(around the boxes found so far), grow it along obstacles until each is closed, merge, and
repeat with the new boxes' routes until no new cell is needed (at most MAX_ROUNDS). Then attach
forecasts, inflate the boxes by the current, and write the summary. Pure computation: the graph
and database writes are the caller's (app.jobs.maps).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

from pydantic import ValidationError

from services.domain import Box, Environment, Mission
from services.forecast.base import ForecastPoint, ForecastProvider, ForecastUnavailable
from services.geo import LocalFrame
from services.mapping.classes import (
    REVIEW_BELOW,
    TRAVERSABLE_MIN,
    CellClass,
    CellClassifier,
    CellRecord,
)
from services.mapping.corridor import corridor_cells, growth
from services.mapping.merge import CellRect, limit_boxes, rectangle_cover, to_boxes
from services.mapping.raster import GeoRaster, Georef, MapInputError
from services.mapping.summary import terrain_summary
from services.routes import routes as geometric_routes
from services.scenarios import inflation_m

MAX_ROUNDS = 3
MAX_CELLS = 20_000  # a corridor this large means a wrong georeference or a huge map
ROUGH_HS_M = 1.0  # above this the replan guard uses 0.7 (services.planning.replan)


@dataclass
class MapResult:
    """Everything the ingest produced. ``box_cells[k]`` are the cell ids merged into box k."""

    cells: list[CellRecord]
    boxes: list[Box]
    box_cells: list[list[str]]
    summary: str
    class_counts: dict[str, int]
    review: list[str]
    classifier: str
    classifier_notes: list[str]
    forecast_source: str
    forecast_notes: list[str]
    max_wave_hs: float
    environment: Environment
    rounds: int
    rows: int = 0  # the raster's cell grid
    cols: int = 0
    stats: dict = field(default_factory=dict)
    origin: tuple[float, float] | None = None  # the frame's WGS84 origin, when georeferenced

    def graph_obstacles(self, map_id: str) -> list[dict]:
        """Obstacle rows for :meth:`services.graph.store.GraphStore.write_map`."""
        return [
            {
                "obstacle_id": f"{map_id}:o{k}",
                "center": b.center,
                "half": b.half,
                "label": b.label,
                "cells": cells,
            }
            for k, (b, cells) in enumerate(zip(self.boxes, self.box_cells, strict=True))
        ]

    def grid(self) -> dict:
        """The raster's cell grid and the cells classified (for :func:`unmapped_points`), with
        each one's terrain class, confidence and wind-turbine flag, in the same order."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "classified": [[c.row, c.col] for c in self.cells],
            "classes": [
                [c.terrain_class, round(c.confidence, 3), c.wind_turbine] for c in self.cells
            ],
        }

    def to_json(self) -> dict:
        """The stored/served form (cells omitted: they live in the graph)."""
        return {
            "boxes": [b.model_dump() for b in self.boxes],
            "summary": self.summary,
            "class_counts": self.class_counts,
            "review": self.review,
            "classifier": self.classifier,
            "classifier_notes": self.classifier_notes,
            "forecast_source": self.forecast_source,
            "forecast_notes": self.forecast_notes,
            "max_wave_hs": self.max_wave_hs,
            "environment": self.environment.model_dump(),
            "cells": len(self.cells),
            "rounds": self.rounds,
            "stats": self.stats,
            "guard_ratio": 0.7 if self.max_wave_hs > ROUGH_HS_M else 0.5,
            "grid": self.grid(),
            **self._wgs84(),
        }

    def _wgs84(self) -> dict:
        """The frame's origin and the boxes' centres in lat/lon (half extents stay metres)."""
        if self.origin is None:
            return {}
        frame = LocalFrame(*self.origin)
        return {
            "origin": {"lat": self.origin[0], "lon": self.origin[1]},
            "boxes_wgs84": [
                {"center": frame.path_latlon([b.center])[0], "half": b.half, "label": b.label}
                for b in self.boxes
            ],
        }


def _label(classes: list[CellClass]) -> str:
    if any(c.wind_turbine for c in classes):
        return "wind turbine"
    return Counter(c.terrain_class for c in classes).most_common(1)[0][0].replace("_", " ")


def ingest(
    raster: GeoRaster,
    start: list[float] | None,
    goal: list[float] | None,
    classifier: CellClassifier,
    forecast: ForecastProvider,
    fallback_forecast: ForecastProvider | None = None,
    when: datetime | None = None,
    map_id: str = "map",
    platform: str = "asv",
    progress: Callable[[str], None] | None = None,
    extra_routes: list[list[tuple[float, float]]] | None = None,
) -> MapResult:
    """Run the pipeline for a route from ``start`` ([north, east, psi] or [north, east]) to
    ``goal`` ([north, east]) over ``raster``; ``extra_routes`` (NED waypoint lists, e.g. a
    plan's predicted path) get a corridor too. Without a route (both None) every cell of the
    map is classified (at most MAX_CELLS). Raises :class:`MapInputError` when the route is off
    the map or the goal is blocked."""
    if platform != "asv":
        raise MapInputError(
            "map ingest produces 2-D boxes for the ASV; AUV obstacles come "
            "from structural drawings (send boxes)"
        )
    when = when or datetime.now(UTC)
    if (start is None) != (goal is None):
        raise MapInputError("give both start and goal, or neither (the whole map)")
    ends = [] if start is None else [("start", start), ("goal", goal)]
    for name, p in ends:
        if not raster.contains_cell(*raster.cell_of(p[0], p[1])):
            raise MapInputError(f"route {name} {p[:2]} lies outside the map")
    say = progress or (lambda s: None)
    fc = _Forecasts(raster, forecast, fallback_forecast, when)
    # the inflation depends on the current: ask at the route's ends first, so every round's
    # routes use the final boxes' size (routes around smaller boxes would leave the corridor)
    probes = [p for _, p in ends] or [raster.cell_center(raster.rows // 2, raster.cols // 2)]
    v_c = max(fc.at(p[0], p[1]).current_ms for p in probes)
    known: dict[tuple[int, int], CellClass] = {}
    rounds, converged = 0, True
    for rounds in range(1, MAX_ROUNDS + 1):  # noqa: B007 (rounds is reported)
        boxes = _boxes(raster, known, inflation_m(platform, v_c))[0]
        todo = _wanted(raster, start, goal, boxes, extra_routes or []) - known.keys()
        if not todo:
            break
        while todo:
            if len(known) + len(todo) > MAX_CELLS:
                raise MapInputError(
                    f"more than {MAX_CELLS} cells to classify; check the "
                    "georeference (m_per_px) and the route"
                )
            order = sorted(todo)
            say(f"round {rounds}: classifying {len(order)} cells ({len(known)} done)")
            for rc, ans in zip(
                order, classifier.classify([raster.patch(*rc) for rc in order]), strict=True
            ):
                known[rc] = ans
            blocked = {rc for rc in order if known[rc].traversability < TRAVERSABLE_MIN}
            todo = growth(raster, blocked, known.keys())
        v_c = max(v_c, max(fc.at(*raster.cell_center(*rc)).current_ms for rc in known))
    else:
        converged = False
    say(f"forecast for {len(known)} cells from {forecast.name}")
    cells: list[CellRecord] = []
    for (r, c), a in sorted(known.items()):
        n, e = raster.cell_center(r, c)
        f = fc.at(n, e)
        ll = raster.latlon(n, e)
        cells.append(
            CellRecord(
                cell_id=f"{map_id}:{r}:{c}",
                row=r,
                col=c,
                north=n,
                east=e,
                terrain_class=a.terrain_class,
                wind_turbine=a.wind_turbine,
                traversability=a.traversability,
                confidence=a.confidence,
                classifier=a.source,
                wind_ms=f.wind_ms,
                wind_dir_deg=f.wind_dir_deg,
                current_ms=f.current_ms,
                current_dir_deg=f.current_dir_deg,
                wave_height_m=f.wave_height_m,
                tidal_state=f.tidal_state,
                lat=ll[0] if ll else None,
                lon=ll[1] if ll else None,
            )
        )
    points = list(fc.cache.values())
    max_hs = max(p.wave_height_m for p in points)
    # v_c: the strongest current on the route (conservative), as used by the last round
    boxes, members, labels = _boxes(raster, known, inflation_m(platform, v_c), map_id)
    env = _mean_environment(points)
    counts = Counter(cl.terrain_class for cl in cells)
    review = [cl.cell_id for cl in cells if cl.confidence < REVIEW_BELOW]
    summary = terrain_summary(
        counts,
        boxes,
        labels,
        env.wind_speed,
        env.wind_from_deg,
        math.hypot(*env.current_ned[:2]),
        math.degrees(math.atan2(env.current_ned[1], env.current_ned[0])) % 360.0,
        max_hs,
        len(review),
    )
    stats = dict(getattr(getattr(classifier, "stats", None), "__dict__", {}))
    notes = (
        []
        if converged
        else [
            f"corridor still growing after {MAX_ROUNDS} rounds: the "
            "last routes' cells are not all classified"
        ]
    )
    if stats.get("gave_up"):
        notes.append(stats["gave_up"])
    if stats.get("fallback_cells"):
        notes.append(
            f"{stats['fallback_cells']} of {len(cells)} cells classified by the chart "
            "classifier (VLM failed or answered invalidly)"
        )
    used = classifier.name if not stats.get("gave_up") or stats.get("answered") else "chart"
    return MapResult(
        cells=cells,
        boxes=boxes,
        box_cells=members,
        summary=summary,
        class_counts=dict(counts),
        review=review,
        classifier=used,
        classifier_notes=notes,
        forecast_source=fc.source,
        forecast_notes=fc.notes,
        max_wave_hs=max_hs,
        environment=env,
        rounds=rounds,
        rows=raster.rows,
        cols=raster.cols,
        stats=stats,
        origin=raster.georef.frame_origin_latlon(),
    )


def unmapped_points(georef: Georef, grid: dict, path: list[list[float]]) -> int:
    """Points of a path ([north, east, ...] m) on the map whose cell was never classified
    (``grid`` as in :meth:`MapResult.to_json`): the plan left the mapped corridor there."""
    known = {tuple(rc) for rc in grid["classified"]}
    n = 0
    for p in path:
        r, c = georef.cell_of(p[0], p[1])
        if 0 <= r < grid["rows"] and 0 <= c < grid["cols"] and (r, c) not in known:
            n += 1
    return n


def _wanted(
    raster: GeoRaster,
    start: list[float] | None,
    goal: list[float] | None,
    boxes: list[Box],
    extra: list[list[tuple[float, float]]],
) -> set[tuple[int, int]]:
    """Cells to classify: the corridor of the straight line, the geometric candidate routes
    around ``boxes`` and ``extra``; every cell when there is no route."""
    if start is None:
        return {(r, c) for r in range(raster.rows) for c in range(raster.cols)}
    try:
        m = Mission(
            platform="asv", start=[start[0], start[1], 0.0], goal=list(goal[:2]), boxes=boxes
        )
    except ValidationError as exc:
        raise MapInputError(
            "the route's goal lies on or next to a non-traversable cell: " + exc.errors()[0]["msg"]
        ) from None
    routes = [[(start[0], start[1]), (goal[0], goal[1])], *geometric_routes(m), *extra]
    return corridor_cells(raster, routes)


def _boxes(
    raster: GeoRaster,
    known: dict[tuple[int, int], CellClass],
    r_inflate: float,
    map_id: str = "map",
) -> tuple[list[Box], list[list[str]], list[str]]:
    """Rectangle cover of the non-traversable cells: boxes, member cell ids, labels."""
    blocked = {rc for rc, a in known.items() if a.traversability < TRAVERSABLE_MIN}
    rects: list[CellRect] = limit_boxes(rectangle_cover(blocked), blocked)
    cover = [
        [(r, c) for r in range(rc.r0, rc.r1) for c in range(rc.c0, rc.c1) if (r, c) in blocked]
        for rc in rects
    ]
    labels = [_label([known[rc] for rc in cs]) for cs in cover]
    members = [[f"{map_id}:{r}:{c}" for r, c in cs] for cs in cover]
    return to_boxes(raster, rects, r_inflate, labels), members, labels


class _Forecasts:
    """Forecast lookups, one per distinct ~100 m point (the models' grids are 0.8-4 km), with
    the fallback provider used -- and noted -- when the chosen one has no answer."""

    def __init__(
        self,
        raster: GeoRaster,
        provider: ForecastProvider,
        fallback: ForecastProvider | None,
        when: datetime,
    ) -> None:
        self.raster, self.provider, self.fallback, self.when = raster, provider, fallback, when
        self.cache: dict[tuple, ForecastPoint] = {}
        self.notes: list[str] = []
        self.source = provider.name

    def at(self, north: float, east: float) -> ForecastPoint:
        ll = self.raster.latlon(north, east)
        key = (round(ll[0], 3), round(ll[1], 3)) if ll else ("local",)
        if key not in self.cache:
            lat, lon = ll if ll else (None, None)
            try:
                f = self.provider.at(lat, lon, north, east, self.when)
            except ForecastUnavailable as exc:
                if self.fallback is None:
                    raise
                self.notes.append(f"{self.provider.name}: {exc}; used {self.fallback.name}")
                self.source = self.fallback.name
                f = self.fallback.at(lat, lon, north, east, self.when)
            self.notes += [x for x in f.notes if x not in self.notes]
            self.cache[key] = f
        return self.cache[key]


def _mean_environment(points: list[ForecastPoint]) -> Environment:
    """Route-mean wind and current, worst sea state, as a mission environment."""
    k = len(points)
    cn = sum(p.current_ms * math.cos(math.radians(p.current_dir_deg)) for p in points) / k
    ce = sum(p.current_ms * math.sin(math.radians(p.current_dir_deg)) for p in points) / k
    wx = sum(p.wind_ms * math.cos(math.radians(p.wind_dir_deg)) for p in points) / k
    wy = sum(p.wind_ms * math.sin(math.radians(p.wind_dir_deg)) for p in points) / k
    tp = [p.wave_period_s for p in points if p.wave_period_s]
    return Environment(
        current_ned=[cn, ce, 0.0],
        wind_speed=min(math.hypot(wx, wy), 40.0),
        wind_from_deg=math.degrees(math.atan2(wy, wx)) % 360.0,
        wave_hs=min(max(p.wave_height_m for p in points), 15.0),
        wave_tp=min(max(tp), 30.0) if tp else 0.0,
    )
