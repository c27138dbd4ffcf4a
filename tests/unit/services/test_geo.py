"""The mission frame on WGS84: round trips, distances and refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from services.geo import GeodesyError, LocalFrame

ORIGINS = [(58.97, 5.73), (-33.9, 151.2), (0.0, 0.0), (70.5, 179.999), (55.0, -3.2)]


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_round_trip_below_a_centimetre_in_the_workspace(lat0: float, lon0: float) -> None:
    frame = LocalFrame(lat0, lon0)
    rng = np.random.default_rng(1)
    for n, e in rng.uniform(-200.0, 200.0, size=(200, 2)):
        lat, lon = frame.to_latlon(n, e)
        n2, e2 = frame.to_ned(lat, lon)
        assert math.hypot(n2 - n, e2 - e) < 0.01


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_north_east_metres_match_the_ellipsoid(lat0: float, lon0: float) -> None:
    """200 m north and 200 m east of the origin are 200 m away on the WGS84 ellipsoid, at
    bearings 0 and 90 deg; a point off the axes keeps its geodesic distance too."""
    frame, geod = LocalFrame(lat0, lon0), Geod(ellps="WGS84")
    for n, e, az in ((200.0, 0.0, 0.0), (0.0, 200.0, 90.0), (-150.0, 120.0, None)):
        lat, lon = frame.to_latlon(n, e)
        fwd, _, dist = geod.inv(lon0, lat0, lon, lat)
        assert dist == pytest.approx(math.hypot(n, e), abs=1e-3)
        if az is not None:
            assert (fwd - az + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)


def test_bad_positions_are_refused_with_the_value() -> None:
    with pytest.raises(GeodesyError, match="origin: latitude 91"):
        LocalFrame(91.0, 0.0)
    frame = LocalFrame(59.0, 5.0)
    with pytest.raises(GeodesyError, match="longitude 200"):
        frame.to_ned(59.0, 200.0)
    with pytest.raises(GeodesyError, match="finite"):
        frame.to_ned(float("nan"), 5.0)
