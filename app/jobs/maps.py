"""The map-ingest job: stored upload -> pipeline -> knowledge graph -> stored result.

Like the plan job it is idempotent (a finished map is left alone; a map whose worker died is
ingested again from the stored raster) and fails with a reason: bad input or no forecast ->
``cannot ingest this map: ...``; the graph database down -> retried with backoff, then
``transient error, retries exhausted: ...``. The classifier and forecast actually used are in
the result, with the reason for any fallback.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import httpx

from app.db import TERMINAL, MapRecord, utcnow
from app.jobs.errors import TransientJobError
from app.runtime import Runtime
from app.settings import Settings
from services.domain import Environment
from services.forecast.base import ForecastUnavailable
from services.forecast.scenario import ScenarioForecast
from services.graph.store import GraphStore, GraphUnavailable
from services.mapping.chart_classifier import ChartColourClassifier
from services.mapping.pipeline import MapResult, ingest
from services.mapping.raster import GeoRaster, Georef, MapInputError, load_raster

log = logging.getLogger("wmplan.maps")


def _update(rt: Runtime, map_id: str, **fields) -> None:
    with rt.db.session() as s:
        row = s.get(MapRecord, map_id, with_for_update=True)
        if row is not None and row.status not in TERMINAL:
            for k, v in fields.items():
                setattr(row, k, v)
            row.touch()


def _fail(rt: Runtime, map_id: str, reason: str) -> None:
    log.error("map %s failed: %s", map_id, reason)
    with rt.db.session() as s:
        row = s.get(MapRecord, map_id, with_for_update=True)
        if row is not None and row.status not in TERMINAL:
            row.status, row.error, row.finished_at = "failed", reason, utcnow()
            row.touch()


def choose_classifier(st: Settings, requested: str):
    """``chart``: the chart-colour classifier. ``auto``: the VLM when Ollama answers, else the
    chart classifier; returns ``(classifier, note or None)``."""
    chart = ChartColourClassifier()
    if requested == "chart":
        return chart, None
    host = st.ollama_host.rstrip("/")
    try:
        httpx.get(host + "/api/version", timeout=2.0).raise_for_status()
    except httpx.HTTPError as exc:
        return chart, (
            f"VLM unavailable (ollama at {host}: {type(exc).__name__}); "
            "chart-colour classifier used"
        )
    from services.llm.ollama_client import OllamaClient
    from services.mapping.vlm import VLMClassifier

    client = OllamaClient(st.ollama_host, st.llm_model, st.vlm_timeout_s)
    return VLMClassifier(client, chart, concurrency=st.vlm_concurrency), None


def choose_forecast(st: Settings, requested: str, env: Environment):
    """``(provider, fallback)``: the scenario adapter answers when a live one cannot."""
    scenario = ScenarioForecast(env)
    if requested == "scenario":
        return scenario, None
    if requested == "metno":
        from services.forecast.metno import MetNoForecast

        if not st.user_agent:
            raise ForecastUnavailable(
                "forecast 'metno' needs WMPLAN_USER_AGENT (an "
                "identifying User-Agent with a contact)"
            )
        return MetNoForecast(
            st.user_agent,
            st.metno_base_url,
            cache_dir=st.data_dir / "cache" / "metno",
            ocean_fallback=scenario,
        ), scenario
    from services.forecast.copernicus import CopernicusForecast

    return CopernicusForecast(st.copernicus_username, st.copernicus_password), scenario


def ingest_with(
    st: Settings,
    raster: GeoRaster,
    start: list[float] | None,
    goal: list[float] | None,
    classifier: str,
    forecast: str,
    env: Environment,
    map_id: str,
    platform: str = "asv",
    progress: Callable[[str], None] | None = None,
) -> tuple[MapResult, dict]:
    """The pipeline with the classifier and forecast chosen from settings (job and CLI alike):
    the result and its stored form, any classifier fallback noted first."""
    clf, note = choose_classifier(st, classifier)
    provider, fallback = choose_forecast(st, forecast, env)
    res = ingest(
        raster,
        start,
        goal,
        clf,
        provider,
        fallback,
        map_id=map_id,
        platform=platform,
        progress=progress,
    )
    doc = res.to_json()
    if note:
        doc["classifier_notes"] = [note, *doc["classifier_notes"]]
    return res, doc


def write_graph(graph: GraphStore, map_id: str, res: MapResult, props: dict) -> dict:
    """Cells, adjacency, obstacles and membership of one ingest into the graph."""
    return graph.write_map(
        map_id, props, [c.to_dict() for c in res.cells], res.graph_obstacles(map_id)
    )


def run_map(rt: Runtime, map_id: str, attempt: int = 0, max_attempts: int = 1) -> None:
    """Ingest ``map_id``. Safe to run again for the same map."""
    with rt.db.session() as s:
        row = s.get(MapRecord, map_id, with_for_update=True)
        if row is None or row.status in TERMINAL:
            return
        row.status, row.attempts = "running", row.attempts + 1
        row.started_at = row.started_at or utcnow()
        row.progress = {"phase": "classify", "note": "", "attempt": row.attempts}
        row.touch()
        req, data = row.request, row.image
    try:
        raster = load_raster(data, Georef(**req["georef"]))
        res, doc = ingest_with(
            rt.settings,
            raster,
            req.get("start"),
            req.get("goal"),
            req.get("classifier", "auto"),
            req.get("forecast", "scenario"),
            Environment(**req.get("environment", {})),
            map_id,
            req.get("platform", "asv"),
            progress=lambda note: _update(
                rt, map_id, progress={"phase": "classify", "note": note, "attempt": attempt + 1}
            ),
        )
        _update(rt, map_id, progress={"phase": "graph", "note": "", "attempt": attempt + 1})
        props = {
            "name": req.get("name", "map"),
            "platform": req.get("platform", "asv"),
            "summary": res.summary,
        }
        graph = rt.graph()
        written = write_graph(graph, map_id, res, props)
    except (MapInputError, ForecastUnavailable, ValueError) as exc:
        _fail(rt, map_id, f"cannot ingest this map: {exc}")
        return
    except GraphUnavailable as exc:
        if attempt + 1 < max_attempts:
            _update(rt, map_id, progress={"phase": "retrying", "note": str(exc)})
            raise TransientJobError(str(exc)) from exc
        _fail(rt, map_id, f"transient error, retries exhausted: {exc}")
        return
    except Exception as exc:
        _fail(rt, map_id, f"internal error: {type(exc).__name__}: {exc}")
        raise
    doc["graph"] = {"uri": graph.uri, **written}
    doc["attribution"] = ["Chart: as uploaded (not for navigation)"] + [
        n for n in doc["forecast_notes"] if "CC BY" in n or "Copernicus" in n
    ]
    with rt.db.session() as s:
        row = s.get(MapRecord, map_id, with_for_update=True)
        if row is None or row.status in TERMINAL:
            return
        row.result, row.status, row.finished_at = doc, "succeeded", utcnow()
        row.progress = {"phase": "done", "note": "", "attempt": attempt + 1}
        row.touch()
