"""A minimal read-only HTTP server until the FastAPI service lands (issue 5).

Serves ``GET /healthz`` and ``GET /v1/platforms`` (vehicles and macro vocabularies) so that
``make run`` starts something real; everything else is a 404 problem+json.
"""

from __future__ import annotations

import json
import sys
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from models.dynamics import PLATFORMS, macro_set

VEHICLES = {"auv": "BlueROV2 Heavy (6-DOF, 8 x T200)", "asv": "Blueboat (3-DOF, 2 x T200)"}


def platforms_document() -> dict:
    """The ``/v1/platforms`` body: each platform's vehicle and macro vocabulary."""
    out = []
    for p in PLATFORMS:
        ms = macro_set(p)
        out.append(
            {
                "platform": p,
                "vehicle": VEHICLES[p],
                "macros": [{"name": m.name, "description": m.description} for m in ms.macros],
            }
        )
    return {"platforms": out}


class _Handler(BaseHTTPRequestHandler):
    def _send(self, status: int, body: dict, ctype: str = "application/json") -> None:
        data = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self) -> None:  # noqa: N802 (http.server API)
        if self.path == "/healthz":
            self._send(200, {"status": "ok", "service": "wmplan", "mode": "placeholder"})
        elif self.path == "/v1/platforms":
            self._send(200, platforms_document())
        else:
            problem = {
                "type": "about:blank",
                "title": "Not Found",
                "status": 404,
                "detail": f"no route {self.path}; this build serves /healthz, /v1/platforms",
            }
            self._send(404, problem, "application/problem+json")

    def log_message(self, fmt: str, *args: object) -> None:
        sys.stderr.write("wmplan: " + fmt % args + "\n")


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Serve until interrupted."""
    httpd = ThreadingHTTPServer((host, port), _Handler)
    print(
        f"wmplan (placeholder service) listening on http://{host}:{httpd.server_port}",
        file=sys.stderr,
        flush=True,
    )
    try:
        httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        httpd.server_close()
