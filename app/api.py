"""The HTTP service: ``create_app(runtime)``; routers for missions/plans and replans, plus
platforms, health, readiness and metrics."""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from sqlalchemy import text

from app import problems
from app.auth import AS_READER, Principal
from app.jobs.queue import make_app
from app.metrics import QUEUE_DEPTH
from app.request_guard import RequestGuard
from app.routes import export as export_api
from app.routes import keys as keys_api
from app.routes import maps as maps_api
from app.routes import plans as plans_api
from app.routes import replan as replan_api
from app.routes import track as track_api
from app.routes import ui as ui_api
from app.runtime import Runtime
from app.schemas import MAX_BODY_BYTES, MAX_MAP_BODY_BYTES
from models.dynamics import PLATFORMS, macro_set, make_vehicle
from services import domain

log = logging.getLogger("wmplan.api")
SWAGGER_DIR = Path(__file__).parent / "ui" / "vendor" / "swagger-ui-5.36.0"
DOCS_ASSETS = "/docs-assets"
VEHICLES = {"auv": "BlueROV2 Heavy (6-DOF, 8 x T200)", "asv": "Blueboat (3-DOF, 2 x T200)"}


def platforms_document() -> dict:
    """Each platform's vehicle, macro vocabulary, state layout and request limits."""
    out = []
    for p in PLATFORMS:
        v = make_vehicle(p)
        out.append(
            {
                "platform": p,
                "vehicle": VEHICLES[p],
                "macros": [
                    {"name": m.name, "description": m.description} for m in macro_set(p).macros
                ],
                "state_names": list(v.state_names),
                "vehicle_radius_m": domain.VEHICLE_RADIUS_M[p],
                "no_sway": p == "asv",
            }
        )
    limits = {
        "max_obstacles": domain.MAX_OBSTACLES,
        "max_half_extent_m": domain.MAX_HALF_EXTENT_M,
        "workspace_half_m": domain.WORKSPACE_HALF_M,
        "max_depth_m": domain.MAX_DEPTH_M,
        "max_step_s": domain.MAX_STEP_S,
        "max_steps": domain.MAX_STEPS,
        "max_body_bytes": MAX_BODY_BYTES,
        "max_map_body_bytes": MAX_MAP_BODY_BYTES,
    }
    return {"platforms": out, "limits": limits}


def install_docs(app: FastAPI) -> None:
    """``/docs``: Swagger UI from the vendored ``swagger-ui-dist`` (no CDN: it works offline);
    its Authorize button takes a key for either scheme of ``app.auth``."""
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.staticfiles import StaticFiles

    app.mount(DOCS_ASSETS, StaticFiles(directory=SWAGGER_DIR), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def docs() -> Response:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="wmplan API",
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png",
        )


def workers_check(rt: Runtime) -> dict:
    """Workers heard from within ``stalled_after_s`` (in this process or anywhere else)."""
    window = rt.settings.stalled_after_s
    try:
        with rt.db.engine.connect() as c:
            n = c.execute(
                text(
                    "SELECT count(*) FROM procrastinate_workers WHERE last_heartbeat "
                    "> now() - make_interval(secs => :s)"
                ),
                {"s": window},
            ).scalar_one()
    except Exception as exc:
        return {"status": "down", "error": str(exc)[:200]}
    if n == 0:
        return {
            "status": "down",
            "alive": 0,
            "effect": f"no worker heartbeat in the last {window:g} s: plans wait in the "
            "queue; start `wmplan worker`",
        }
    return {"status": "ok", "alive": n}


def models_check(rt: Runtime) -> dict:
    """How this process's rollouts run now per platform (``Runtime.rollouts``): ``ok`` once
    every platform has a step kernel or compiled rollouts, or when neither is switched on."""
    st = rt.settings
    rollouts = {p: rt.rollouts(p) for p in ("asv", "auv")}
    doc = {
        "rollouts": rollouts,
        "compiled": sorted(p for p, r in rollouts.items() if r == "compiled"),
        "kernels": {p: rt.kernel_status(p) for p in rollouts} if st.kernels else "off",
    }
    if not (st.compile or st.kernels):
        return {"status": "ok", **doc, "note": "compile and kernels are off: eager rollouts"}
    if all(r != "eager" for r in rollouts.values()):
        return {"status": "ok", **doc}
    return {
        "status": "warming",
        **doc,
        "effect": "plans and replans of a platform on eager rollouts are 10-50x slower",
    }


def graph_check(rt: Runtime) -> dict:
    """The knowledge graph: reported, not required (only map ingest needs it; its jobs retry)."""
    effect = "map ingest jobs retry until it is back"
    if not rt.settings.neo4j_uri and not rt.graph_started():
        return {
            "status": "not_started",
            "embedded": True,
            "effect": "started by the first map ingest",
        }
    try:
        agent = rt.graph().ping()
        return {"status": "ok", "server": agent, "embedded": not rt.settings.neo4j_uri}
    except Exception as exc:
        return {"status": "down", "error": str(exc)[:200], "effect": effect}


def create_app(rt: Runtime) -> FastAPI:
    queue = make_app(rt.db.url, sync=True)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        queue.open()
        try:
            yield
        finally:
            queue.close()

    app = FastAPI(
        title="wmplan",
        version="0.1.0",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        description="World-model-grounded LLM planning for marine robots near offshore "
        "wind farms. Errors are RFC 9457 problem documents.",
    )
    app.state.rt, app.state.queue = rt, queue
    st = rt.settings
    app.add_middleware(
        RequestGuard,
        key_rate=st.rate_limit_per_s,
        key_burst=st.rate_limit_burst,
        addr_rate=st.anon_rate_limit_per_s,
        addr_burst=st.anon_rate_limit_burst,
    )
    problems.install(app)
    app.include_router(plans_api.router)
    app.include_router(replan_api.router)
    app.include_router(export_api.router)
    app.include_router(maps_api.router)
    app.include_router(keys_api.router)
    app.include_router(track_api.router)
    app.include_router(ui_api.router)
    install_docs(app)

    @app.get("/v1/platforms", responses=problems.ERRORS)
    def platforms(_: Principal = AS_READER) -> dict:
        """Vehicles, macro vocabularies, state layouts and request limits."""
        return platforms_document()

    @app.get("/healthz")
    def healthz() -> dict:
        """Liveness: the process serves requests."""
        return {"status": "ok", "service": "wmplan"}

    @app.get("/readyz", responses={503: {"description": "a required dependency is down"}})
    def readyz() -> JSONResponse:
        """Database, queue and a live worker are required; the models, graph and LLM are
        reported (rollouts run eager until a step kernel or the compiled ones are ready;
        planning degrades to geometric skeletons without the LLM; map ingest waits for the
        graph)."""
        checks: dict[str, dict] = {}
        try:
            with rt.db.engine.connect() as c:
                c.execute(text("SELECT 1"))
            checks["database"] = {"status": "ok", "embedded": rt.embedded}
        except Exception as exc:
            checks["database"] = {"status": "down", "error": str(exc)[:200]}
        try:
            with rt.db.engine.connect() as c:
                n = c.execute(
                    text("SELECT count(*) FROM procrastinate_jobs WHERE status = 'todo'")
                ).scalar_one()
            checks["queue"] = {"status": "ok", "waiting": n}
        except Exception as exc:
            checks["queue"] = {"status": "down", "error": str(exc)[:200]}
        checks["workers"] = workers_check(rt)
        checks["models"] = models_check(rt)
        checks["graph"] = graph_check(rt)
        llm = rt.llm.status()
        checks["llm"] = {
            **llm,
            "deadline_s": rt.settings.llm_deadline_for(llm["backend"]),
            "breaker": rt.llm_breaker.status(),
        }
        ok = all(checks[k]["status"] == "ok" for k in ("database", "queue", "workers"))
        return JSONResponse(
            {"status": "ready" if ok else "not_ready", "checks": checks},
            status_code=200 if ok else 503,
        )

    @app.get("/metrics", response_class=Response)
    def metrics() -> Response:
        """Prometheus text format."""
        with contextlib.suppress(Exception), rt.db.engine.connect() as c:
            rows = c.execute(
                text(
                    "SELECT status::text, count(*) FROM procrastinate_jobs "
                    "WHERE status IN ('todo', 'doing') GROUP BY status"
                )
            )
            counts = dict(rows.all())
            for st in ("todo", "doing"):
                QUEUE_DEPTH.labels(st).set(counts.get(st, 0))
        return Response(generate_latest(), media_type=CONTENT_TYPE_LATEST)

    return app
