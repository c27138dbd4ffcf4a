"""WGS84 <-> the mission's local NED frame (x north, y east, z down, metres).

The local frame is an azimuthal equidistant projection (``+proj=aeqd``) on the WGS84
ellipsoid centred on the mission's origin: distances and bearings from the origin are exact,
and within the 500 m workspace the scale error elsewhere is below 1e-8 (a tenth of a
millimetre), so planning in flat metres loses nothing. A transverse Mercator zone (UTM) would
put a mission that straddles a zone edge into two frames and carries a 4e-4 scale factor; a
tangent plane through ECEF needs a rotation and an altitude for every point. Depth (AUV) and
altitude are metres and pass through unchanged (+z down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from pyproj import Transformer

MAX_LAT_DEG = 84.0  # beyond this a polar stereographic frame would be the right choice


class GeodesyError(ValueError):
    """A latitude/longitude that is not a place on Earth (the message names the value)."""


def check_latlon(lat: float, lon: float, what: str = "position") -> None:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise GeodesyError(f"{what}: latitude and longitude must be finite")
    if abs(lat) > MAX_LAT_DEG:
        raise GeodesyError(f"{what}: latitude {lat} is outside +-{MAX_LAT_DEG} deg")
    if not -180.0 <= lon <= 180.0:
        raise GeodesyError(f"{what}: longitude {lon} is outside [-180, 180] deg")


@lru_cache(maxsize=256)
def _transformer(lat0: float, lon0: float) -> Transformer:
    crs = f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +ellps=WGS84 +units=m +no_defs"
    return Transformer.from_crs("EPSG:4326", crs, always_xy=True)


@dataclass(frozen=True)
class LocalFrame:
    """The NED frame whose origin is ``(lat, lon)`` (degrees, WGS84)."""

    lat: float
    lon: float

    def __post_init__(self) -> None:
        check_latlon(self.lat, self.lon, "origin")

    def to_ned(self, lat: float, lon: float) -> tuple[float, float]:
        """(north, east) metres of a WGS84 position."""
        check_latlon(lat, lon)
        east, north = _transformer(self.lat, self.lon).transform(lon, lat)
        return float(north), float(east)

    def to_latlon(self, north: float, east: float) -> tuple[float, float]:
        """(lat, lon) degrees of a local position (metres)."""
        lon, lat = _transformer(self.lat, self.lon).transform(east, north, direction="INVERSE")
        return float(lat), float(lon)

    def path_latlon(self, path: list[list[float]]) -> list[list[float]]:
        """A local path ``[[n, e, (z)], ...]`` as ``[[lat, lon, (z)], ...]`` (degrees, 1e-8
        deg ~ 1 mm)."""
        out = []
        for p in path:
            lat, lon = self.to_latlon(p[0], p[1])
            out.append([round(lat, 8), round(lon, 8), *p[2:]])
        return out
