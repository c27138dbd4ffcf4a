"""HTTP request and response bodies (the OpenAPI schema is generated from these)."""

from __future__ import annotations

import base64
import binascii
import hashlib
import math
from datetime import datetime
from typing import ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    model_validator,
)

from services.domain import MAX_OBSTACLES, Box, Environment, Label, LatLon, Mission, Platform
from services.geo import GeodesyError, LocalFrame
from services.mapping.pipeline import MAX_CELLS
from services.mapping.raster import Georef, MapInputError, probe_image

MAX_BODY_BYTES = 256 * 1024  # a mission with MAX_OBSTACLES boxes is ~10 KiB
MAX_IMAGE_BYTES = 8 * 1024 * 1024  # an uploaded chart raster (PNG/JPEG)
MAX_MAP_BODY_BYTES = MAX_IMAGE_BYTES * 4 // 3 + 64 * 1024  # base64 of it + the JSON around
MAP_ORIGIN_M = 1.0  # a mission's origin and its map's may differ by this much
PlannerName = Literal["grad_mpc", "gradient", "gradient_robust", "uniform", "no_wm"]
VEHICLE_ID = r"^[A-Za-z0-9._-]{1,64}$"


def booleans_as_numbers(
    data: object, bool_fields: frozenset[str] = frozenset(), path: str = ""
) -> str | None:
    """The path of the first JSON ``true``/``false`` standing where a number belongs (pydantic
    would read it as 1 / 0), or None. ``bool_fields``: the dotted paths that are booleans."""
    if isinstance(data, bool):
        return None if path in bool_fields else path or "body"
    if isinstance(data, dict):
        subs = ((f"{path}.{k}" if path else str(k), v) for k, v in data.items())
    elif isinstance(data, list):
        subs = ((f"{path}[{i}]", v) for i, v in enumerate(data))
    else:
        return None
    for sub, v in subs:
        hit = booleans_as_numbers(v, bool_fields, sub)
        if hit:
            return hit
    return None


class RequestBody(BaseModel):
    """A request body: unknown members refused, and booleans never read as numbers (only the
    members named in ``BOOL_FIELDS`` are booleans)."""

    model_config = ConfigDict(extra="forbid")
    BOOL_FIELDS: ClassVar[frozenset[str]] = frozenset()

    @model_validator(mode="before")
    @classmethod
    def _no_boolean_numbers(cls, data: object) -> object:
        hit = booleans_as_numbers(data, cls.BOOL_FIELDS)
        if hit:
            raise ValueError(f"{hit}: true/false is not a number")
        return data


def body_hash(body: BaseModel) -> str:
    """SHA-256 of a validated request body (idempotency keys, telemetry replays)."""
    return hashlib.sha256(body.model_dump_json().encode()).hexdigest()


class Budget(BaseModel):
    """Optimizer caps: fewer rounds give a faster, rougher plan."""

    model_config = ConfigDict(extra="forbid")
    cd_rounds: int = Field(40, ge=0, le=40, description="phase-2 coordinate-descent rounds")
    adam_iters: int = Field(
        15, ge=0, le=15, description="phase-3 Adam iterations, at most (3 without a gain stop it)"
    )


class Options(BaseModel):
    model_config = ConfigDict(extra="forbid")
    use_llm: bool = Field(True, description="ask the LLM for a skeleton (once)")
    budget: Budget | None = None


EXAMPLE_MISSION = {
    "platform": "asv",
    "vehicle_id": "blueboat-01",
    "name": "survey-leg-3",
    "start": [0.0, 0.0, 0.0],
    "goal": [12.0, 2.0],
    "boxes": [{"center": [6.0, 0.5], "half": [1.2, 1.2], "label": "tower T07"}],
    "environment": {
        "current_ned": [0.1, 0.05],
        "wind_speed": 4.0,
        "wind_from_deg": 270.0,
        "wave_hs": 0.4,
        "wave_tp": 4.0,
    },
    "planner": "gradient",
    "options": {"use_llm": True},
}


class MissionRequest(RequestBody):
    """A mission for one vehicle. Geometry as in :class:`services.domain.Mission`: ``start`` is
    the pose (AUV ``[x, y, z, phi, theta, psi]`` or ``[x, y, z, psi]``, ASV ``[x, y, psi]``),
    ``goal`` the position (AUV 3 values NED, ASV 2), ``boxes`` the inflated obstacles.

    With ``origin`` (WGS84) the local frame is placed on the globe, and ``frame: "wgs84"``
    gives every position as latitude, longitude (degrees) instead of north, east (m): start
    ``[lat, lon, psi]`` (ASV) or ``[lat, lon, depth, (phi, theta,) psi]``, goal ``[lat, lon,
    (depth)]``, box centres likewise; angles stay radians and box half extents metres."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [EXAMPLE_MISSION]})
    BOOL_FIELDS: ClassVar[frozenset[str]] = frozenset({"options.use_llm"})
    platform: Platform
    vehicle_id: str = Field(pattern=VEHICLE_ID)
    name: Label = "mission"
    start: list[float] = Field(min_length=3, max_length=6)
    goal: list[float] = Field(min_length=2, max_length=3)
    boxes: list[Box] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    map_id: str | None = Field(
        None,
        pattern=r"^[0-9a-f]{32}$",
        description="an ingested map (POST /v1/maps) whose boxes and "
        "terrain summary replace ``boxes`` (ASV)",
    )
    environment: Environment = Field(default_factory=Environment)
    planner: PlannerName = "gradient"
    options: Options = Field(default_factory=Options)
    origin: LatLon | None = Field(
        None, description="WGS84 origin of the local NED frame (responses then carry lat/lon)"
    )
    frame: Literal["ned", "wgs84"] = Field(
        "ned", description="``wgs84``: start, goal and box centres are lat/lon (needs origin)"
    )
    _mission: Mission = PrivateAttr()

    @model_validator(mode="after")
    def _as_mission(self) -> MissionRequest:
        if self.map_id is not None:
            if self.boxes:
                raise ValueError("give either boxes or map_id, not both")
            if self.platform != "asv":
                raise ValueError("map_id is for the ASV (maps give 2-D boxes)")
        self._mission = self._build(self.boxes, self.environment)  # the domain's messages
        return self

    def mission(self) -> Mission:
        """The validated domain mission (built once, at validation; without a map's boxes)."""
        return self._mission

    def with_map(self, result: dict) -> Mission:
        """The mission on a map's result: its boxes and terrain summary; its environment unless
        the request gave one; the sea state never below the map's (the replan guard then uses
        0.7 when the map saw Hs > 1 m). Raises ValueError (e.g. the goal in a map box)."""
        env = (
            self.environment
            if "environment" in self.model_fields_set
            else Environment(**result["environment"])
        )
        env = env.model_copy(update={"wave_hs": max(env.wave_hs, result["max_wave_hs"])})
        origin = self._map_origin(result.get("origin"))
        m = self._build([Box(**b) for b in result["boxes"]], env, map_boxes=True, origin=origin)
        return m.model_copy(update={"terrain_summary": result["summary"]})

    def _map_origin(self, stored: dict | None) -> LatLon | None:
        """The mission's origin on a map: the request's, the map's when the request gave none;
        both must name the same frame (within MAP_ORIGIN_M), since the map's boxes are NED."""
        if stored is None or self.origin is None:
            return self.origin or (None if stored is None else LatLon(**stored))
        n, e = LocalFrame(self.origin.lat, self.origin.lon).to_ned(stored["lat"], stored["lon"])
        if math.hypot(n, e) > MAP_ORIGIN_M:
            raise ValueError(
                f"origin is {math.hypot(n, e):.1f} m from the map's origin "
                f"({stored['lat']}, {stored['lon']}); the map's boxes are in its frame"
            )
        return self.origin

    def _local(
        self, boxes: list[Box], map_boxes: bool, origin: LatLon | None
    ) -> tuple[list[float], list[float], list[Box]]:
        """Start, goal and boxes in local NED metres (converted from ``frame: wgs84``; a map's
        boxes are NED already)."""
        if self.frame == "ned":
            return list(self.start), list(self.goal), boxes
        if origin is None:
            raise ValueError('frame "wgs84" needs origin: {lat, lon}')
        frame = LocalFrame(origin.lat, origin.lon)

        def ned(p: list[float], what: str) -> list[float]:
            try:
                return [*frame.to_ned(p[0], p[1]), *p[2:]]
            except GeodesyError as exc:
                raise ValueError(str(exc).replace("position", what, 1)) from None

        local = boxes
        if not map_boxes:
            local = [
                b.model_copy(update={"center": ned(b.center, f"boxes[{i}].center")})
                for i, b in enumerate(boxes)
            ]
        return ned(self.start, "start"), ned(self.goal, "goal"), local

    def _build(
        self,
        boxes: list[Box],
        env: Environment,
        map_boxes: bool = False,
        origin: LatLon | None = None,
    ) -> Mission:
        origin = origin or self.origin
        start, goal, boxes = self._local(boxes, map_boxes, origin)
        try:
            return Mission(
                name=self.name,
                platform=self.platform,
                start=start,
                goal=goal,
                boxes=boxes,
                environment=env,
                origin=origin,
            )
        except ValidationError as exc:
            raise ValueError(
                "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())
            ) from None


class StepOut(BaseModel):
    macro: str
    duration: float


class Progress(BaseModel):
    phase: str | None = None
    best_J: float | None = None
    attempt: int | None = None
    note: str | None = None
    worker: str | None = Field(None, description="host:pid of the worker running it")


class PlanOut(BaseModel):
    id: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    platform: str
    vehicle_id: str
    planner: str
    name: str
    progress: Progress
    steps: list[StepOut] | None = Field(None, description="current plan (after replans)")
    predicted: dict | None = Field(None, description="J, goal distance, path, collision field")
    predicted_path: list[list[float]] | None = Field(None, description="1 Hz positions, m")
    predicted_path_wgs84: list[list[float]] | None = Field(
        None,
        description="the same positions as [lat, lon, (depth)], when the mission has an origin",
    )
    origin: LatLon | None = Field(None, description="the mission frame's WGS84 origin")
    safety: dict | None = Field(
        None,
        description="``safe`` false, with ``warnings``, when "
        "the predicted path enters an obstacle box or ends more than "
        "``goal_tolerance_m`` from the goal; ``min_clearance_m`` "
        "between the hull and the nearest box",
    )
    candidates: list[dict] | None = None
    phases: list[dict] | None = None
    llm: dict | None = None
    map_check: dict | None = Field(
        None,
        description="missions on a map: does the predicted path stay on cells the map classified",
    )
    error: str | None = None
    attempts: int
    version: int
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    plan_time_s: float | None = Field(
        None,
        description="seconds from the job's start to "
        "the plan, the LLM wait included (= timings.total_s)",
    )
    timings: dict | None = Field(
        None,
        description="llm_wait_s, optimize_s (rollout_s of it inside the world model), total_s, "
        "and how the rollouts ran (compiled, rollouts)",
    )
    links: dict[str, str]


class PlanPage(BaseModel):
    items: list[PlanOut]
    next_cursor: str | None = None


def finite_list(v: list[float], name: str) -> list[float]:
    for i, x in enumerate(v):
        if not math.isfinite(x):
            raise ValueError(f"{name}[{i}] must be finite")
    return v


class MapRequest(RequestBody):
    """A chart raster to turn into obstacle boxes along a route. ``image_base64``: PNG or JPEG
    (at most 8 MiB); ``georef``: where it lies; ``start``/``goal``: the route ([north, east]
    m in the mission frame; ``start`` may carry a heading; both omitted: the whole map).
    ``classifier``: ``auto`` (the VLM when Ollama answers, else the chart-colour classifier) or
    ``chart``. ``forecast``:
    ``scenario`` (from ``environment``), ``metno`` or ``copernicus`` (live; the scenario answers
    where they cannot, and the result says so)."""

    model_config = ConfigDict(extra="forbid")
    platform: Literal["asv"] = "asv"
    name: Label = "map"
    image_base64: str = Field(min_length=16, max_length=MAX_IMAGE_BYTES * 4 // 3 + 4)
    georef: Georef
    start: list[float] | None = Field(None, min_length=2, max_length=3)
    goal: list[float] | None = Field(None, min_length=2, max_length=2)
    classifier: Literal["auto", "chart"] = "auto"
    forecast: Literal["scenario", "metno", "copernicus"] = "scenario"
    environment: Environment = Field(default_factory=Environment)
    _image: bytes = PrivateAttr()

    @model_validator(mode="after")
    def _check(self) -> MapRequest:
        if (self.start is None) != (self.goal is None):
            raise ValueError("give both start and goal, or neither (the whole map is classified)")
        route = (
            []
            if self.start is None
            else [finite_list(self.start, "start"), finite_list(self.goal, "goal")]
        )
        try:
            self._image = base64.b64decode(self.image_base64, validate=True)
        except (binascii.Error, ValueError):
            raise ValueError("image_base64 is not valid base64") from None
        try:
            w, h = probe_image(self._image, self.georef, route)
        except MapInputError as exc:
            raise ValueError(str(exc)) from None
        cells = int(w * self.georef.m_per_px) * int(h * self.georef.m_per_px)
        if not route and cells > MAX_CELLS:
            raise ValueError(
                f"without a route every cell is classified: {cells} cells is more "
                f"than {MAX_CELLS}; give start and goal"
            )
        return self

    def image(self) -> bytes:
        return self._image

    def stored(self) -> dict:
        """The request without the image (stored beside it)."""
        return self.model_dump(exclude={"image_base64"})


class MapOut(BaseModel):
    id: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    platform: str
    name: str
    progress: dict
    classifier: str | None = Field(None, description="the classifier that answered")
    forecast_source: str | None = None
    class_counts: dict[str, int] | None = None
    boxes: list[Box] | None = Field(None, description="merged, inflated obstacle boxes")
    summary: str | None = Field(None, description="terrain summary given to the LLM")
    review: list[str] | None = Field(None, description="cells below 0.7 confidence")
    max_wave_hs: float | None = None
    guard_ratio: float | None = Field(None, description="replan guard for missions on it")
    result: dict | None = Field(None, description="everything else the ingest reported")
    error: str | None = None
    attempts: int
    version: int
    created_at: datetime
    finished_at: datetime | None = None
    links: dict[str, str]
