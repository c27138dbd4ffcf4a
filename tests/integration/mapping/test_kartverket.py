"""Kartverket WMTS tiles through httpx against a local tile server; mosaic, georeference,
disk cache, errors."""

from __future__ import annotations

import math

import pytest

from services.mapping.kartverket import KartverketCharts
from services.mapping.raster import MapInputError
from tests.tile_server import TileServer, tile_colour

UA = "wmplan-tests/0.1 ops@example.com"
LAT0, LON0 = 59.0, 5.0


def _tile_of(lat: float, lon: float, z: int) -> tuple[int, int]:
    n = 2**z
    s = math.sin(math.radians(lat))
    return int((lon + 180) / 360 * n), int((0.5 - math.log((1 + s) / (1 - s)) / (4 * math.pi)) * n)


def test_chart_mosaic_is_georeferenced_and_cached(tmp_path):
    srv = TileServer("/v1/wmts/1.0.0")
    try:
        charts = KartverketCharts(UA, tmp_path, base_url=srv.url)
        r = charts.chart((LAT0, LON0), (-40.0, 40.0), (-40.0, 40.0), zoom=17, m_per_px=0.2)
        assert r.pixels.shape == (400, 400, 3) and r.georef.top_left() == (40.0, -40.0)
        assert r.georef.origin_latlon == [LAT0, LON0]
        # every pixel shows the colour of the tile that covers its lat/lon
        for row, col in ((0, 0), (200, 200), (399, 399), (10, 390)):
            n, e = 40.0 - (row + 0.5) * 0.2, -40.0 + (col + 0.5) * 0.2
            lat, lon = r.latlon(n, e)
            assert tuple(r.pixels[row, col]) == tile_colour(*_tile_of(lat, lon, 17))
        assert {q["ua"] for q in srv.requests} == {UA}
        assert all("/sjokartraster/default/webmercator/17/" in q["path"] for q in srv.requests)
        n_first = len(srv.requests)
        assert n_first == charts.requests >= 1
        again = KartverketCharts(UA, tmp_path, base_url=srv.url)
        again.chart((LAT0, LON0), (-40.0, 40.0), (-40.0, 40.0), zoom=17, m_per_px=0.2)
        assert again.requests == 0 and len(srv.requests) == n_first  # the disk cache
    finally:
        srv.close()


def test_missing_tiles_and_oversized_extents_are_clear_errors(tmp_path):
    srv = TileServer("/v1/wmts/1.0.0", missing={_tile_of(LAT0, LON0, 17)})
    try:
        charts = KartverketCharts(UA, tmp_path, base_url=srv.url)
        with pytest.raises(MapInputError, match="HTTP 404 for tile 17/"):
            charts.chart((LAT0, LON0), (-5.0, 5.0), (-5.0, 5.0), zoom=17)
        with pytest.raises(MapInputError, match="within 2000"):
            charts.chart((LAT0, LON0), (0.0, 5000.0), (0.0, 10.0))
        with pytest.raises(MapInputError, match="more than 64 tiles"):
            charts.chart((LAT0, LON0), (0.0, 1900.0), (0.0, 1900.0), zoom=19)
    finally:
        srv.close()
