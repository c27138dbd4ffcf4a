"""Maps: upload a chart raster for ingest (a job), read its status and result."""

from __future__ import annotations

import hashlib

from fastapi import APIRouter, Query, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from sqlalchemy import and_, or_, select

from app.auth import AS_OPERATOR, AS_READER, Principal
from app.db import MapRecord
from app.jobs.queue import defer_map
from app.problems import ERRORS, Problem
from app.routes.plans import STATUS_PATTERN, cached_json, decode_cursor, encode_cursor
from app.schemas import MapOut, MapRequest
from services.mapping.raster import CELL_M, Georef

router = APIRouter(prefix="/v1", responses=ERRORS)
RESULT_FIELDS = (
    "classifier",
    "forecast_source",
    "class_counts",
    "boxes",
    "summary",
    "review",
    "max_wave_hs",
    "guard_ratio",
)


def map_out(m: MapRecord) -> MapOut:
    res = dict(m.result or {})
    res.pop("grid", None)  # the classified-cell list is for plan checks, not for clients
    top = {k: res.pop(k, None) for k in RESULT_FIELDS}
    return MapOut(
        id=m.id,
        status=m.status,
        platform=m.platform,
        name=m.name,
        progress=m.progress or {},
        result=res or None,
        error=m.error,
        attempts=m.attempts,
        version=m.version,
        created_at=m.created_at,
        finished_at=m.finished_at,
        links={"self": f"/v1/maps/{m.id}"},
        **top,
    )


def get_map_record(request: Request, map_id: str) -> MapRecord | None:
    with request.app.state.rt.db.session() as s:
        return s.get(MapRecord, map_id) if len(map_id) <= 64 else None


@router.post(
    "/maps",
    status_code=202,
    response_model=MapOut,
    summary="Upload a chart raster; the ingest runs in a worker",
    responses={202: {"description": "accepted; poll Location"}},
)
def create_map(request: Request, req: MapRequest, who: Principal = AS_OPERATOR):
    """Queue a map ingest. The raster is stored with the job, so any worker can (re)do it."""
    rt = request.app.state.rt
    data = req.image()
    with rt.db.session() as s:  # row + job in one transaction
        row = MapRecord(
            platform=req.platform,
            name=req.name,
            request=req.stored(),
            image=data,
            image_sha256=hashlib.sha256(data).hexdigest(),
            progress={"phase": "queued"},
            attempts=0,
            version=1,
            created_by=who.id,
        )
        s.add(row)
        s.flush()
        row.job_id = defer_map(request.app.state.queue, s, row.id)
        body = jsonable_encoder(map_out(row))
    return JSONResponse(body, status_code=202, headers={"Location": f"/v1/maps/{row.id}"})


class MapPage(BaseModel):
    items: list[MapOut]
    next_cursor: str | None = None


@router.get("/maps", response_model=MapPage, responses={304: {"description": "unchanged"}})
def list_maps(
    request: Request,
    _: Principal = AS_READER,
    status: str | None = Query(None, pattern=STATUS_PATTERN),
    limit: int = Query(20, ge=1, le=100),
    cursor: str | None = Query(None, max_length=400),
):
    """Newest first; pass ``next_cursor`` back as ``cursor`` for the next page."""
    q = select(MapRecord).order_by(MapRecord.created_at.desc(), MapRecord.id.desc())
    q = q.limit(limit + 1)
    if status:
        q = q.where(MapRecord.status == status)
    if cursor:
        ts, mid = decode_cursor(cursor)
        q = q.where(
            or_(MapRecord.created_at < ts, and_(MapRecord.created_at == ts, MapRecord.id < mid))
        )
    with request.app.state.rt.db.session() as s:
        rows = list(s.scalars(q))
    nxt = encode_cursor(rows[limit - 1]) if len(rows) > limit else None
    return cached_json(request, MapPage(items=[map_out(m) for m in rows[:limit]], next_cursor=nxt))


@router.get(
    "/maps/{map_id}",
    response_model=MapOut,
    responses={304: {"description": "unchanged (If-None-Match)"}},
)
def get_map(request: Request, map_id: str, _: Principal = AS_READER):
    """Status, class counts, boxes, terrain summary, review list, classifier and forecast
    sources (``result`` has the rest: notes, graph counts, attribution)."""
    return cached_json(request, map_out(_map_or_404(request, map_id)))


class MapCells(BaseModel):
    top_left_ned: list[float] = Field(description="the raster's top-left corner, north, east m")
    m_per_px: float
    width_px: int
    height_px: int
    cell_m: float = Field(
        description="cell size, m: cell (row, col) spans north top - (row + 1) cell_m to "
        "top - row cell_m, east left + col cell_m to left + (col + 1) cell_m"
    )
    cells: list[list] = Field(
        description="[row, col, terrain class, confidence, wind turbine] of each classified cell"
    )


def _map_or_404(request: Request, map_id: str) -> MapRecord:
    m = get_map_record(request, map_id)
    if m is None:
        raise Problem(404, "Not Found", f"no map {map_id!r}")
    return m


@router.get("/maps/{map_id}/cells", response_model=MapCells)
def get_map_cells(request: Request, map_id: str, _: Principal = AS_READER):
    """Where the raster lies in the mission frame, and each classified 1 m cell's class and
    confidence (empty until the ingest has finished)."""
    m = _map_or_404(request, map_id)
    georef = Georef(**m.request["georef"])
    grid = (m.result or {}).get("grid") or {}
    done = grid.get("classified", [])
    # maps ingested before the grid kept each cell's class show them as unknown
    classes = grid.get("classes") or [["unknown", None, False]] * len(done)
    cells = [[r, c, *k] for (r, c), k in zip(done, classes, strict=True)]
    width, height = _image_size(m.image)
    doc = MapCells(
        top_left_ned=list(georef.top_left()),
        m_per_px=georef.m_per_px,
        width_px=width,
        height_px=height,
        cell_m=CELL_M,
        cells=cells,
    )
    return cached_json(request, doc)


@router.get(
    "/maps/{map_id}/image",
    response_class=Response,
    responses={200: {"content": {"image/png": {}, "image/jpeg": {}}}},
)
def get_map_image(request: Request, map_id: str, _: Principal = AS_READER) -> Response:
    """The chart raster as uploaded."""
    m = _map_or_404(request, map_id)
    media = "image/png" if m.image.startswith(b"\x89PNG") else "image/jpeg"
    tag = f'"{m.image_sha256[:32]}"'
    if request.headers.get("if-none-match") == tag:
        return Response(status_code=304, headers={"ETag": tag})
    return Response(m.image, media_type=media, headers={"ETag": tag})


def _image_size(data: bytes) -> tuple[int, int]:
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return im.size
