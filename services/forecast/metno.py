"""MET Norway Locationforecast 2.0 (wind, gust) and Oceanforecast 2.0 (current, waves).

Follows the Terms of Service (../shared/reference/external-apis.md section 1): an identifying
User-Agent (required; generic ones are refused with 403), coordinates at most 4 decimals (also
the cache key), no request before ``Expires``, then ``If-Modified-Since`` with the exact
``Last-Modified`` string (304 keeps the cached body), back-off on 429 (``Retry-After`` when
sent) and 5xx with a stale copy served if one exists. Oceanforecast answers 422 outside its
model area: that is :class:`OutsideCoverage`, and the ocean fields then come from the fallback
provider with a note saying so. Data: MET Norway, CC BY 4.0.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from email.utils import parsedate_to_datetime
from pathlib import Path

import httpx

from services.forecast.base import (
    ForecastPoint,
    ForecastProvider,
    ForecastUnavailable,
    OutsideCoverage,
)

log = logging.getLogger(__name__)
BASE_URL = "https://api.met.no/weatherapi"
ATTRIBUTION = "Forecast data: MET Norway (api.met.no), CC BY 4.0"
GENERIC_AGENTS = ("python-httpx", "python-requests", "okhttp", "curl/", "dalvik")


def _parse_http_date(value: str | None) -> float | None:
    if not value:
        return None
    try:
        return parsedate_to_datetime(value).timestamp()
    except (TypeError, ValueError):
        return None


class MetNoForecast:
    """Args: ``user_agent`` identifying the application and a contact (required),
    ``base_url``, ``cache_dir`` (persist the cache across processes; None = memory only),
    ``ocean_fallback`` (answers current/waves where Oceanforecast has no coverage),
    ``max_retries`` for 429/5xx/transport errors, ``timeout_s`` per request."""

    name = "metno"

    def __init__(
        self,
        user_agent: str,
        base_url: str = BASE_URL,
        cache_dir: Path | None = None,
        ocean_fallback: ForecastProvider | None = None,
        max_retries: int = 3,
        backoff_s: float = 1.0,
        timeout_s: float = 10.0,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.time,
    ) -> None:
        ua = (user_agent or "").strip()
        if not ua or any(g in ua.lower() for g in GENERIC_AGENTS):
            raise ValueError(
                "MET Norway needs an identifying User-Agent with a contact, e.g. "
                "'wmplan/0.1 ops@example.com' (set WMPLAN_USER_AGENT)"
            )
        self.base_url = base_url.rstrip("/")
        self.cache_dir = cache_dir
        self.ocean_fallback = ocean_fallback
        self.max_retries = max_retries
        self.backoff_s = backoff_s
        self.sleep = sleep
        self.clock = clock
        self.warnings: list[str] = []
        self.requests = 0  # HTTP requests sent (tests check the cache)
        self._mem: dict[str, dict] = {}
        self._lock = threading.Lock()
        self._http = httpx.Client(
            timeout=timeout_s,
            follow_redirects=True,
            headers={"User-Agent": ua, "Accept-Encoding": "gzip, deflate"},
        )

    def close(self) -> None:
        self._http.close()

    # --- cache -------------------------------------------------------------------------
    def _cache_path(self, key: str) -> Path | None:
        if self.cache_dir is None:
            return None
        safe = key.replace("/", "_").replace("?", "_").replace("&", "_").replace("=", "")
        return self.cache_dir / f"{safe}.json"

    def _cached(self, key: str) -> dict | None:
        if key in self._mem:
            return self._mem[key]
        p = self._cache_path(key)
        if p is not None and p.exists():
            try:
                self._mem[key] = json.loads(p.read_text())
                return self._mem[key]
            except (OSError, ValueError):
                return None
        return None

    def _store(self, key: str, entry: dict) -> None:
        self._mem[key] = entry
        p = self._cache_path(key)
        if p is not None:
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = p.with_suffix(".tmp")
            tmp.write_text(json.dumps(entry))
            tmp.replace(p)

    # --- HTTP --------------------------------------------------------------------------
    def get(self, product: str, lat: float, lon: float) -> dict:
        """The GeoJSON document of ``product`` (e.g. ``locationforecast/2.0/complete``)."""
        query = f"lat={lat:.4f}&lon={lon:.4f}"  # ToS: at most 4 decimals, also the cache key
        key = f"{product}?{query}"
        with self._lock:
            cached = self._cached(key)
            if cached is not None and self.clock() < cached.get("expires", 0):
                return cached["body"]
            return self._fetch(product, query, key, cached)

    def _fetch(self, product: str, query: str, key: str, cached: dict | None) -> dict:
        url = f"{self.base_url}/{product}?{query}"
        headers = {}
        if cached is not None and cached.get("last_modified"):
            headers["If-Modified-Since"] = cached["last_modified"]
        last_error = ""
        for attempt in range(self.max_retries + 1):
            try:
                self.requests += 1
                r = self._http.get(url, headers=headers)
            except httpx.TransportError as exc:
                last_error = f"MET Norway unreachable: {exc}"
                self._backoff(attempt, None)
                continue
            if r.status_code == 304 and cached is not None:
                cached["expires"] = _parse_http_date(r.headers.get("Expires")) or self.clock() + 600
                self._store(key, cached)
                return cached["body"]
            if r.status_code in (200, 203):
                if r.status_code == 203:
                    msg = f"MET Norway {product} is deprecated or beta (HTTP 203)"
                    log.warning(msg)
                    self.warnings.append(msg)
                try:
                    body = r.json()
                except ValueError:
                    raise ForecastUnavailable(
                        f"MET Norway {product} sent a body that is not JSON"
                    ) from None
                self._store(
                    key,
                    {
                        "body": body,
                        "last_modified": r.headers.get("Last-Modified"),
                        "expires": _parse_http_date(r.headers.get("Expires")) or self.clock() + 600,
                    },
                )
                return body
            if r.status_code == 422:
                raise OutsideCoverage(f"{product} does not cover lat {query} (HTTP 422)")
            if r.status_code == 403:
                raise ForecastUnavailable(
                    "MET Norway refused the request (HTTP 403): check that "
                    "WMPLAN_USER_AGENT identifies this service"
                )
            if r.status_code == 404:
                raise ForecastUnavailable(f"MET Norway has no {product} data for {query}")
            if r.status_code == 429 or r.status_code >= 500:
                last_error = f"MET Norway answered HTTP {r.status_code}"
                self._backoff(attempt, r.headers.get("Retry-After"))
                continue
            raise ForecastUnavailable(f"MET Norway answered HTTP {r.status_code} for {product}")
        if cached is not None:  # serve stale rather than nothing, and say so
            self.warnings.append(f"{last_error}; using the cached {product} from before")
            return cached["body"]
        raise ForecastUnavailable(f"{last_error} after {self.max_retries + 1} tries")

    def _backoff(self, attempt: int, retry_after: str | None) -> None:
        if attempt >= self.max_retries:
            return
        wait = self.backoff_s * 2**attempt
        if retry_after:
            try:
                wait = max(wait, float(retry_after))
            except ValueError:
                when = _parse_http_date(retry_after)
                if when is not None:
                    wait = max(wait, when - self.clock())
        self.sleep(min(wait, 60.0))

    # --- the interface -----------------------------------------------------------------
    def at(
        self, lat: float | None, lon: float | None, north: float, east: float, when: datetime
    ) -> ForecastPoint:
        if lat is None or lon is None:
            raise ForecastUnavailable(
                "the map has no geographic reference (origin_latlon or "
                "top_left_latlon); MET Norway needs lat/lon"
            )
        loc = _nearest_step(self.get("locationforecast/2.0/complete", lat, lon), when)
        inst = loc["data"].get("instant", {}).get("details", {})
        notes = [ATTRIBUTION]
        try:
            ocean = _nearest_step(self.get("oceanforecast/2.0/complete", lat, lon), when)
            od = ocean["data"].get("instant", {}).get("details", {})
            current_ms = float(od.get("sea_water_speed", 0.0))
            current_dir = float(od.get("sea_water_to_direction", 0.0))
            hs = float(od.get("sea_surface_wave_height", 0.0))
            tp = None  # Oceanforecast has no wave period (Copernicus VTPK has)
        except OutsideCoverage as exc:
            if self.ocean_fallback is None:
                raise
            fb = self.ocean_fallback.at(lat, lon, north, east, when)
            notes.append(f"{exc}; current and waves from {fb.source}")
            current_ms, current_dir, hs, tp = (
                fb.current_ms,
                fb.current_dir_deg,
                fb.wave_height_m,
                fb.wave_period_s,
            )
        notes += self.warnings
        return ForecastPoint(
            wind_ms=float(inst.get("wind_speed", 0.0)),
            wind_dir_deg=float(inst.get("wind_from_direction", 0.0)),
            gust_ms=inst.get("wind_speed_of_gust"),
            current_ms=current_ms,
            current_dir_deg=current_dir,
            wave_height_m=hs,
            wave_period_s=tp,
            source=self.name,
            valid_time=loc["time"],
            notes=notes,
        )


def _nearest_step(doc: dict, when: datetime) -> dict:
    """The timeseries entry closest to ``when`` (UTC)."""
    try:
        series = doc["properties"]["timeseries"]
    except (KeyError, TypeError):
        raise ForecastUnavailable("MET Norway document has no properties.timeseries") from None
    if not series:
        raise ForecastUnavailable("MET Norway timeseries is empty")
    t = when.astimezone(UTC).timestamp() if when.tzinfo else when.replace(tzinfo=UTC).timestamp()

    def dt(entry: dict) -> float:
        try:
            return abs(datetime.fromisoformat(entry["time"].replace("Z", "+00:00")).timestamp() - t)
        except (KeyError, ValueError):
            return math.inf

    return min(series, key=dt)
