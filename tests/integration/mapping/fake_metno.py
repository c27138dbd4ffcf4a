"""A local HTTP server speaking MET Norway's Locationforecast/Oceanforecast 2.0 for tests.

Payloads follow ../shared/reference/external-apis.md section 1 (GeoJSON Feature, lon first,
``properties.timeseries[].data.instant.details``; ``wind_speed_of_gust`` only in complete;
Oceanforecast with its five variables and no wave period). ``script[path]`` is a list of
behaviours consumed per request: ``200`` (the payload, with Expires/Last-Modified), ``304``,
``(status, headers)``. Requests are recorded with their headers.
"""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

LAST_MODIFIED = "Sun, 13 Dec 2026 11:02:41 GMT"
EXPIRES = "Sun, 13 Dec 2026 11:33:07 GMT"


def location_doc(lat: float, lon: float) -> dict:
    steps = []
    for h, (ws, wd, gust) in enumerate(
        [(7.4, 238.1, 10.9), (8.2, 246.7, 12.3), (8.9, 251.0, 13.0)]
    ):
        steps.append(
            {
                "time": f"2026-12-13T{12 + h:02d}:00:00Z",
                "data": {
                    "instant": {
                        "details": {
                            "air_pressure_at_sea_level": 1002.7,
                            "air_temperature": 5.8,
                            "cloud_area_fraction": 96.1,
                            "dew_point_temperature": 3.9,
                            "fog_area_fraction": 0.0,
                            "relative_humidity": 87.4,
                            "wind_from_direction": wd,
                            "wind_speed": ws,
                            "wind_speed_of_gust": gust,
                            "wind_speed_percentile_10": ws - 1.4,
                            "wind_speed_percentile_90": ws + 1.6,
                        }
                    },
                    "next_1_hours": {
                        "summary": {"symbol_code": "cloudy"},
                        "details": {"precipitation_amount": 0.1},
                    },
                },
            }
        )
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [lon, lat, 0]},
        "properties": {
            "meta": {
                "updated_at": "2026-12-13T10:51:17Z",
                "units": {
                    "wind_speed": "m/s",
                    "wind_from_direction": "degrees",
                    "wind_speed_of_gust": "m/s",
                    "air_temperature": "celsius",
                },
            },
            "timeseries": steps,
        },
    }


def ocean_doc(lat: float, lon: float) -> dict:
    steps = [
        {
            "time": f"2026-12-13T{12 + h:02d}:00:00Z",
            "data": {
                "instant": {
                    "details": {
                        "sea_surface_wave_from_direction": 243.4 + h,
                        "sea_surface_wave_height": 1.3 + 0.1 * h,
                        "sea_water_speed": 0.18 + 0.01 * h,
                        "sea_water_temperature": 8.1,
                        "sea_water_to_direction": 220.0 + h,
                    }
                }
            },
        }
        for h in range(3)
    ]
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [lon + 0.0004, lat]},
        "properties": {
            "meta": {
                "updated_at": "2026-12-13T06:00:00Z",
                "units": {
                    "sea_surface_wave_height": "m",
                    "sea_water_speed": "m/s",
                    "sea_water_to_direction": "degrees",
                    "sea_surface_wave_from_direction": "degrees",
                    "sea_water_temperature": "celsius",
                },
            },
            "timeseries": steps,
        },
    }


class FakeMetNo:
    def __init__(self) -> None:
        self.script: dict[str, list] = {}
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802
                path, _, query = self.path.partition("?")
                q = dict(p.split("=") for p in query.split("&") if "=" in p)
                outer.requests.append({"path": path, "query": q, "headers": dict(self.headers)})
                product = path.split("/weatherapi/")[-1]
                beh = outer.script.get(product, [200])
                beh = beh.pop(0) if len(beh) > 1 else beh[0]
                if beh == 200:
                    lat, lon = float(q["lat"]), float(q["lon"])
                    doc = (ocean_doc if product.startswith("ocean") else location_doc)(lat, lon)
                    return self._send(
                        200,
                        json.dumps(doc).encode(),
                        {
                            "Content-Type": "application/json",
                            "Expires": EXPIRES,
                            "Last-Modified": LAST_MODIFIED,
                        },
                    )
                if beh == 304:
                    return self._send(304, b"", {"Expires": EXPIRES})
                status, headers = beh
                self._send(status, b'{"error": "scripted"}', headers)

            def _send(self, code: int, body: bytes, headers: dict) -> None:
                self.send_response(code)
                for k, v in headers.items():
                    self.send_header(k, v)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/weatherapi"
        self._t = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> FakeMetNo:
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
