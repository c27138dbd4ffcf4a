"""Kartverket sea-chart tiles -> a georeferenced raster in the mission's NED frame.

WMTS cache, REST template (../shared/reference/external-apis.md section 3.1):
``https://cache.kartverket.no/v1/wmts/1.0.0/sjokartraster/default/webmercator/{z}/{y}/{x}.png``,
256 x 256 px web-mercator tiles. Tiles are cached on disk forever (charts change rarely; the
WMS is limited to 300 calls per IP per day, so never fetch twice), requests carry an identifying
User-Agent, and the result keeps the attribution "© Kartverket" (CC BY 4.0) and the "not for
navigation" notice. Off by default: nothing here runs unless asked (`wmplan map fetch`).
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

from services.geo import LocalFrame
from services.mapping.raster import GeoRaster, Georef, MapInputError

BASE_URL = "https://cache.kartverket.no/v1/wmts/1.0.0"
LAYER = "sjokartraster"
TILE_PX = 256
MAX_TILES = 64
MAX_SPAN_M = 2000.0
ATTRIBUTION = "© Kartverket (CC BY 4.0); sea-chart raster, not for navigation"
R_MERCATOR = 6378137.0  # EPSG:3857 sphere radius


class KartverketCharts:
    """Args: ``user_agent`` (identify the service), ``cache_dir`` (tiles), ``base_url``, ``layer``,
    ``timeout_s`` per tile."""

    def __init__(
        self,
        user_agent: str,
        cache_dir: Path,
        base_url: str = BASE_URL,
        layer: str = LAYER,
        timeout_s: float = 20.0,
    ) -> None:
        self.cache_dir = Path(cache_dir)
        self.base_url, self.layer = base_url.rstrip("/"), layer
        self.requests = 0
        self._http = httpx.Client(
            timeout=timeout_s, follow_redirects=True, headers={"User-Agent": user_agent}
        )

    def close(self) -> None:
        self._http.close()

    def tile(self, z: int, x: int, y: int) -> np.ndarray:
        """One tile as RGB uint8 ``(256, 256, 3)``, from the disk cache when present."""
        path = self.cache_dir / self.layer / str(z) / str(y) / f"{x}.png"
        if not path.exists():
            url = f"{self.base_url}/{self.layer}/default/webmercator/{z}/{y}/{x}.png"
            self.requests += 1
            try:
                r = self._http.get(url)
            except httpx.HTTPError as exc:
                raise MapInputError(
                    f"Kartverket tile {z}/{y}/{x} could not be fetched: {exc}"
                ) from None
            if r.status_code != 200:
                raise MapInputError(
                    f"Kartverket answered HTTP {r.status_code} for tile {z}/{y}/{x} ({url})"
                )
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_bytes(r.content)
            tmp.replace(path)
        try:
            return np.asarray(Image.open(io.BytesIO(path.read_bytes())).convert("RGB"))
        except OSError as exc:
            path.unlink(missing_ok=True)
            raise MapInputError(f"Kartverket tile {z}/{y}/{x} is not an image: {exc}") from None

    def chart(
        self,
        origin_latlon: tuple[float, float],
        north_range: tuple[float, float],
        east_range: tuple[float, float],
        zoom: int = 18,
        m_per_px: float = 0.1,
    ) -> GeoRaster:
        """The chart over ``north_range`` x ``east_range`` (m, NED of the mission frame whose
        origin is ``origin_latlon``), resampled north-up at ``m_per_px`` (nearest pixel)."""
        (n0, n1), (e0, e1) = north_range, east_range
        if not (0 < n1 - n0 <= MAX_SPAN_M and 0 < e1 - e0 <= MAX_SPAN_M):
            raise MapInputError(f"chart extent must be within {MAX_SPAN_M} m on each side")
        lat0, lon0 = origin_latlon
        H, W = round((n1 - n0) / m_per_px), round((e1 - e0) / m_per_px)
        north = n1 - (np.arange(H) + 0.5) * m_per_px
        east = e0 + (np.arange(W) + 0.5) * m_per_px
        # Separable axes: within MAX_SPAN_M the meridians' convergence moves a pixel < 1 mm.
        frame = LocalFrame(lat0, lon0)
        lat = np.array([frame.to_latlon(n, 0.0)[0] for n in north])
        lon = np.array([frame.to_latlon(0.0, e)[1] for e in east])
        n_world = TILE_PX * 2**zoom
        px = (lon + 180.0) / 360.0 * n_world
        s = np.sin(np.radians(lat))
        py = (0.5 - np.log((1 + s) / (1 - s)) / (4 * math.pi)) * n_world
        tx0, tx1 = int(px.min() // TILE_PX), int(px.max() // TILE_PX)
        ty0, ty1 = int(py.min() // TILE_PX), int(py.max() // TILE_PX)
        if (tx1 - tx0 + 1) * (ty1 - ty0 + 1) > MAX_TILES:
            raise MapInputError(
                f"the chart needs more than {MAX_TILES} tiles at zoom {zoom}; "
                "lower the zoom or the extent"
            )
        mosaic = np.zeros(((ty1 - ty0 + 1) * TILE_PX, (tx1 - tx0 + 1) * TILE_PX, 3), np.uint8)
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                r, c = (ty - ty0) * TILE_PX, (tx - tx0) * TILE_PX
                mosaic[r : r + TILE_PX, c : c + TILE_PX] = self.tile(zoom, tx, ty)
        rows = np.clip((py - ty0 * TILE_PX).astype(int), 0, mosaic.shape[0] - 1)
        cols = np.clip((px - tx0 * TILE_PX).astype(int), 0, mosaic.shape[1] - 1)
        pixels = mosaic[rows[:, None], cols[None, :]]
        return GeoRaster(
            pixels, Georef(m_per_px=m_per_px, top_left_ned=[n1, e0], origin_latlon=[lat0, lon0])
        )
