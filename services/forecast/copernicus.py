"""Copernicus Marine currents (uo/vo) and waves (VHM0/VMDR/VTPK) via the ``copernicusmarine``
toolbox (optional extra: ``pip install 'wmplan[copernicus]'``).

Credentials come from settings (``WMPLAN_COPERNICUS_USERNAME`` / ``..._PASSWORD``) and are
passed explicitly: without them the toolbox would prompt interactively, which would hang a
server, so missing credentials are an error here. Dataset IDs are settings too (Copernicus
renames datasets at releases; reference: external-apis.md section 2.3). Not exercised against
the live service in this repository's tests (no credentials, no network): only its error paths.
"""

from __future__ import annotations

import math
from datetime import datetime, timedelta

from services.forecast.base import ForecastPoint, ForecastUnavailable

CURRENTS = "cmems_mod_glo_phy_anfc_0.083deg_PT1H-m"  # global analysis-forecast, hourly surface
WAVES = "cmems_mod_glo_wav_anfc_0.083deg_PT3H-i"  # global waves, 3-hourly
BOX_DEG = 0.05  # half-size of the subset around the point


class CopernicusForecast:
    name = "copernicus"

    def __init__(
        self,
        username: str | None,
        password: str | None,
        currents_dataset: str = CURRENTS,
        waves_dataset: str = WAVES,
    ) -> None:
        if not username or not password:
            raise ForecastUnavailable(
                "Copernicus Marine needs credentials: set "
                "WMPLAN_COPERNICUS_USERNAME and WMPLAN_COPERNICUS_PASSWORD"
            )
        try:
            import copernicusmarine  # noqa: F401
        except ImportError:
            raise ForecastUnavailable(
                "the copernicusmarine toolbox is not installed: pip install 'wmplan[copernicus]'"
            ) from None
        self.username, self.password = username, password
        self.currents_dataset, self.waves_dataset = currents_dataset, waves_dataset

    def _point(
        self, dataset: str, variables: list[str], lat: float, lon: float, when: datetime
    ) -> dict[str, float]:
        import copernicusmarine as cm

        try:
            ds = cm.open_dataset(
                dataset_id=dataset,
                variables=variables,
                username=self.username,
                password=self.password,
                minimum_latitude=lat - BOX_DEG,
                maximum_latitude=lat + BOX_DEG,
                minimum_longitude=lon - BOX_DEG,
                maximum_longitude=lon + BOX_DEG,
                start_datetime=when - timedelta(hours=2),
                end_datetime=when + timedelta(hours=2),
                minimum_depth=0.0,
                maximum_depth=1.0,
                coordinates_selection_method="nearest",
            )
            near = ds.sel(latitude=lat, longitude=lon, time=when, method="nearest")
            return {v: float(near[v].values.ravel()[0]) for v in variables}
        except Exception as exc:  # the toolbox raises its own types; all mean "no data"
            raise ForecastUnavailable(f"Copernicus {dataset}: {exc}") from exc

    def at(
        self, lat: float | None, lon: float | None, north: float, east: float, when: datetime
    ) -> ForecastPoint:
        if lat is None or lon is None:
            raise ForecastUnavailable(
                "the map has no geographic reference; Copernicus needs lat/lon"
            )
        cur = self._point(self.currents_dataset, ["uo", "vo"], lat, lon, when)
        wav = self._point(self.waves_dataset, ["VHM0", "VMDR", "VTPK"], lat, lon, when)
        return ForecastPoint(
            current_ms=math.hypot(cur["uo"], cur["vo"]),
            current_dir_deg=math.degrees(math.atan2(cur["uo"], cur["vo"])) % 360.0,  # to, from N
            wave_height_m=wav["VHM0"],
            wave_period_s=wav["VTPK"],
            source=self.name,
            notes=["Contains Copernicus Marine Service information"],
        )
