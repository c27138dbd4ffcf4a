"""MET Norway adapter through httpx against a local server speaking its protocol; the
scenario adapter; Copernicus' error paths."""

from __future__ import annotations

import importlib.util
from datetime import UTC, datetime

import pytest

from services.domain import Environment
from services.forecast.base import ForecastUnavailable, OutsideCoverage
from services.forecast.copernicus import CopernicusForecast
from services.forecast.metno import MetNoForecast
from services.forecast.scenario import ScenarioForecast
from tests.integration.mapping.fake_metno import LAST_MODIFIED, FakeMetNo

UA = "wmplan-tests/0.1 ops@example.com"
WHEN = datetime(2026, 12, 13, 13, 10, tzinfo=UTC)
ENV = Environment(
    current_ned=[0.1, 0.1], wind_speed=5.0, wind_from_deg=200.0, wave_hs=0.4, wave_tp=4.0
)


class Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _client(srv: FakeMetNo, clock: Clock, sleeps: list, **kw) -> MetNoForecast:
    return MetNoForecast(
        UA,
        srv.url,
        clock=clock,
        sleep=sleeps.append,
        backoff_s=0.5,
        ocean_fallback=ScenarioForecast(ENV),
        **kw,
    )


def test_user_agent_is_required_and_not_generic():
    for ua in ("", "python-httpx/0.28.1", "python-requests/2.32"):
        with pytest.raises(ValueError, match="identifying User-Agent"):
            MetNoForecast(ua)


def test_forecast_point_from_both_products_with_identification_and_4_decimals():
    with FakeMetNo() as srv:
        fc = _client(srv, Clock(datetime(2026, 12, 13, 11, 10, tzinfo=UTC).timestamp()), [])
        p = fc.at(59.123456789, 4.987654321, 0.0, 0.0, WHEN)
        assert {r["path"] for r in srv.requests} == {
            "/weatherapi/locationforecast/2.0/complete",
            "/weatherapi/oceanforecast/2.0/complete",
        }
        for r in srv.requests:
            assert r["query"] == {"lat": "59.1235", "lon": "4.9877"}
            assert r["headers"]["User-Agent"] == UA
            assert "gzip" in r["headers"]["Accept-Encoding"]
    assert p.valid_time == "2026-12-13T13:00:00Z"  # nearest step to 13:10
    assert (p.wind_ms, p.wind_dir_deg, p.gust_ms) == (8.2, 246.7, 12.3)
    assert p.current_ms == pytest.approx(0.19) and p.current_dir_deg == pytest.approx(221.0)
    assert p.wave_height_m == pytest.approx(1.4) and p.wave_period_s is None
    assert p.source == "metno" and any("CC BY 4.0" in n for n in p.notes)


def test_cache_honours_expires_then_revalidates_with_if_modified_since(tmp_path):
    before = datetime(2026, 12, 13, 11, 10, tzinfo=UTC).timestamp()
    clock = Clock(before)
    with FakeMetNo() as srv:
        srv.script["locationforecast/2.0/complete"] = [200, 304]
        fc = _client(srv, clock, [], cache_dir=tmp_path)
        fc.get("locationforecast/2.0/complete", 59.1, 5.1)
        fc.get("locationforecast/2.0/complete", 59.1, 5.1)  # before Expires: no request
        assert len(srv.requests) == 1
        clock.t = before + 3600  # after Expires: revalidate
        doc = fc.get("locationforecast/2.0/complete", 59.1, 5.1)
        assert len(srv.requests) == 2
        assert srv.requests[1]["headers"]["If-Modified-Since"] == LAST_MODIFIED
        assert doc["properties"]["timeseries"]  # the cached body, kept on 304
        # a new process finds the cache on disk
        fresh = _client(srv, Clock(before), [], cache_dir=tmp_path)
        fresh.get("locationforecast/2.0/complete", 59.1, 5.1)
        assert len(srv.requests) == 2


def test_429_backs_off_using_retry_after_then_succeeds():
    sleeps: list[float] = []
    with FakeMetNo() as srv:
        srv.script["locationforecast/2.0/complete"] = [(429, {"Retry-After": "7"}), 200]
        fc = _client(srv, Clock(0.0), sleeps)
        fc.get("locationforecast/2.0/complete", 59.1, 5.1)
    assert sleeps == [7.0] and len(srv.requests) == 2


def test_5xx_exhausted_serves_the_stale_copy_and_says_so():
    sleeps: list[float] = []
    with FakeMetNo() as srv:
        srv.script["locationforecast/2.0/complete"] = [
            200,
            (503, {}),
            (503, {}),
            (503, {}),
            (503, {}),
        ]
        clock = Clock(0.0)
        fc = _client(srv, clock, sleeps, max_retries=3)
        fc.get("locationforecast/2.0/complete", 59.1, 5.1)
        clock.t = 1e12  # long expired
        doc = fc.get("locationforecast/2.0/complete", 59.1, 5.1)
    assert doc["properties"]["timeseries"]
    assert sleeps == [0.5, 1.0, 2.0]  # exponential back-off between the four tries
    assert any("503" in w and "cached" in w for w in fc.warnings)


def test_422_outside_coverage_uses_the_fallback_with_a_note_and_403_is_clear():
    with FakeMetNo() as srv:
        srv.script["oceanforecast/2.0/complete"] = [(422, {})]
        fc = _client(srv, Clock(0.0), [])
        p = fc.at(71.5, 30.0, 0.0, 0.0, WHEN)
        assert p.wind_ms == 8.2  # Locationforecast still answered
        assert p.wave_height_m == ENV.wave_hs and p.current_ms == pytest.approx(0.1414, abs=1e-3)
        assert any("HTTP 422" in n and "scenario" in n for n in p.notes)
        with pytest.raises(OutsideCoverage):
            fc.get("oceanforecast/2.0/complete", 71.5, 30.0)
        srv.script["locationforecast/2.0/complete"] = [(403, {})]
        with pytest.raises(ForecastUnavailable, match="403.*WMPLAN_USER_AGENT"):
            _client(srv, Clock(0.0), []).get("locationforecast/2.0/complete", 60.0, 5.0)


def test_no_geographic_reference_is_a_clear_error():
    with pytest.raises(ForecastUnavailable, match="no geographic reference"):
        MetNoForecast(UA).at(None, None, 0.0, 0.0, WHEN)


def test_scenario_adapter_answers_from_the_environment():
    p = ScenarioForecast(ENV).at(None, None, 3.0, 4.0, WHEN)
    assert p.current_ms == pytest.approx(0.1414, abs=1e-3) and p.current_dir_deg == 45.0
    assert (p.wind_ms, p.wind_dir_deg, p.wave_height_m, p.wave_period_s) == (5.0, 200.0, 0.4, 4.0)


def test_copernicus_needs_credentials_and_the_extra():
    with pytest.raises(ForecastUnavailable, match="WMPLAN_COPERNICUS_USERNAME"):
        CopernicusForecast(None, None)
    if importlib.util.find_spec("copernicusmarine") is None:  # the optional extra is absent
        with pytest.raises(ForecastUnavailable, match=r"pip install 'wmplan\[copernicus\]'"):
            CopernicusForecast("user", "secret")
