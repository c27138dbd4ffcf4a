"""Forecast adapters behind one interface (:class:`base.ForecastProvider`): the scenario
adapter (default; answers from the mission environment, as the paper did), MET Norway
Locationforecast + Oceanforecast (:mod:`metno`), Copernicus Marine (:mod:`copernicus`,
optional extra)."""
