"""The scenario adapter: answers from the mission's environment block (the default).

The paper answered its forecast interface "by a filter over the simulator configuration"; this
is that filter: uniform wind, current and sea state over the map, from
:class:`services.domain.Environment`.
"""

from __future__ import annotations

import math
from datetime import datetime

from services.domain import Environment
from services.forecast.base import ForecastPoint


class ScenarioForecast:
    name = "scenario"

    def __init__(self, env: Environment, tidal_state: str = "unknown") -> None:
        self.env = env
        self.tidal_state = tidal_state

    def at(
        self, lat: float | None, lon: float | None, north: float, east: float, when: datetime
    ) -> ForecastPoint:
        cn, ce = self.env.current_ned[0], self.env.current_ned[1]
        return ForecastPoint(
            wind_ms=self.env.wind_speed,
            wind_dir_deg=self.env.wind_from_deg,
            current_ms=math.hypot(cn, ce),
            current_dir_deg=math.degrees(math.atan2(ce, cn)) % 360.0,
            wave_height_m=self.env.wave_hs,
            wave_period_s=self.env.wave_tp or None,
            tidal_state=self.tidal_state,
            source=self.name,
        )
