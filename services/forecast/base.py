"""The forecast interface and its record."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from datetime import datetime
from typing import Protocol


class ForecastUnavailable(RuntimeError):  # noqa: N818 (service-level name)
    """No forecast for this point from this provider (the reason is in the message)."""


class OutsideCoverage(ForecastUnavailable):
    """The provider does not cover the location (MET Norway Oceanforecast HTTP 422)."""


@dataclass(frozen=True)
class ForecastPoint:
    """Conditions at one place and time. Directions: wind *from*, current *toward*, waves
    *from* (meteorological / oceanographic conventions, degrees clockwise from north)."""

    wind_ms: float = 0.0
    wind_dir_deg: float = 0.0
    gust_ms: float | None = None
    current_ms: float = 0.0
    current_dir_deg: float = 0.0
    wave_height_m: float = 0.0
    wave_period_s: float | None = None
    tidal_state: str = "unknown"
    source: str = "scenario"
    valid_time: str | None = None  # ISO-8601 UTC of the forecast step used
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


class ForecastProvider(Protocol):
    name: str

    def at(
        self, lat: float | None, lon: float | None, north: float, east: float, when: datetime
    ) -> ForecastPoint:
        """Conditions at a point: geographic (``lat``, ``lon`` deg; None when the map has no
        geographic reference) and local NED (``north``, ``east`` m), at UTC time ``when``."""
        ...
